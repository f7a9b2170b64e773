"""Telemetry over zenoh: bounded, never-blocking publishing, schemas, recording."""
