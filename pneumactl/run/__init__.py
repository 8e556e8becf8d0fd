"""The live loop: pacing, interlocks, safe shutdown."""
