"""The daemon's runtime: scheduler, per-tick pipeline, watchdog, lifecycle, recorder."""
