# No callbacks (tests, quick checks).
