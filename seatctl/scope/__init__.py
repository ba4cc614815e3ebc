"""The live scope: a read-only web page on the daemon's telemetry or on a recording."""
