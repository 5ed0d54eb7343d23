"""Geometry in the local NED frame: geodetic conversion, fence files and vectorised obstacle queries."""
