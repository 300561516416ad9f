"""Serial device drivers: ADIS16354 bridge, u-blox receiver."""
