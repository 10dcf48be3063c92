"""Unit tests of the OpenDRIVE map library (paas.maps)."""
