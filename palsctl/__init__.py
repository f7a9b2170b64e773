"""palsctl: the PALS controller daemon that runs on the ECU (never imports plant_sim)."""
