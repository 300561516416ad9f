"""GNSS side: UBX framing and decoding, GPS time, geodesy helpers."""
