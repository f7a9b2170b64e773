"""plant_sim: the simulated PALS SUV (nonlinear full car, PMSM actuators, sensors,
driver, ISO manoeuvres) used as a batch simulator and, on a bench, as a CAN node.

The controller (palsctl) never imports this package.
"""
