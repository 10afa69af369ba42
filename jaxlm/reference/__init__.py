"""Independent references the baker is checked against: Mitsuba 3 (`mitsuba`, a dev extra,
imported on first use) and the scenes both are compared on (`cases`)."""
