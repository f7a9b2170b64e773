"""The bus contract in code: DBC codec with AUTOSAR E2E profile 1 protection,
per-message receive state, python-can transports, bus load and logging."""
