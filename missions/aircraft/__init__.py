"""The aircraft: vehicle performance (turn radius, speeds, endurance), cameras (sensor, footprint,
spacing and trigger distance), and TOML profiles of both with the bundled presets."""
