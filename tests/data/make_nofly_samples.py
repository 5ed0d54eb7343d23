"""Generate the public-style no-fly samples in tests/data (seeded; plausible, made-up data).

- ``nofly_airports_sample.geojson``: a national no-fly file as published by aviation
  authorities or community lists: airport Points with ``type: airport``, ``restriction:
  NO_FLY`` and a ``radius_km``; restricted-area Polygons (``class: RESTRICTED``,
  ``zone_type: NO_FLY_ZONE``); a few navaid Points without radius (ignored, with a warning).
  Spread over a country-sized box (lat 47.3..54.9, lon 6.0..14.9). Names and positions are
  invented: this is test data, not a claim about any real airspace.
- ``nofly_zones_sample.kml``: KML 2.2 Placemarks as drawn in Google Earth: polygons, one
  MultiGeometry of two polygons, an inclusion area (ExtendedData role) and a pin (Point).

Run ``python tests/data/make_nofly_samples.py`` to rewrite both; :func:`national_file` also
builds bigger files for the load-time test.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
COUNTRY = (47.3, 6.0, 54.9, 14.9)  # lat_min, lon_min, lat_max, lon_max
RADII_KM = (1.5, 2.5, 3.0, 5.0, 8.0)


def _ring(rng: np.random.Generator, lat: float, lon: float, r_m: float, k: int = 8) -> list[list[float]]:
    """A star-shaped ring of ``k`` vertices around (lat, lon), closed, counter-clockwise, [lon, lat]."""
    th = (np.arange(k) + rng.uniform(0.0, 0.8, k)) * (2 * math.pi / k)  # gaps < pi: star-shaped about the centre
    rr = r_m * rng.uniform(0.6, 1.0, k)
    la = lat + rr * np.cos(th) / 111_132.0
    lo = lon + rr * np.sin(th) / (111_320.0 * math.cos(math.radians(lat)))
    ring = [[round(float(b), 6), round(float(a), 6)] for a, b in zip(la, lo)][::-1]  # sin/cos order is clockwise in lon/lat
    return ring + [ring[0]]


def national_file(n_airports: int, n_areas: int, n_navaids: int, seed: int) -> dict:
    """A FeatureCollection of ``n_airports`` airport Points, ``n_areas`` restricted Polygons and
    ``n_navaids`` role-less Points without radius, uniformly over :data:`COUNTRY`."""
    rng = np.random.default_rng(seed)
    la0, lo0, la1, lo1 = COUNTRY
    feats = []
    for i in range(n_airports):
        lat, lon = rng.uniform(la0, la1), rng.uniform(lo0, lo1)
        feats.append({"type": "Feature",
                      "properties": {"name": f"Sample Airfield {i:04d}", "type": "airport", "restriction": "NO_FLY",
                                     "radius_km": float(rng.choice(RADII_KM))},
                      "geometry": {"type": "Point", "coordinates": [round(float(lon), 5), round(float(lat), 5)]}})
    for i in range(n_areas):
        lat, lon = rng.uniform(la0, la1), rng.uniform(lo0, lo1)
        props = {"name": f"Restricted area R-{i:03d}"}
        props.update({"class": "RESTRICTED"} if i % 2 == 0 else {"zone_type": "NO_FLY_ZONE"})
        feats.append({"type": "Feature", "properties": props,
                      "geometry": {"type": "Polygon", "coordinates": [_ring(rng, lat, lon, float(rng.uniform(1000, 4000)))]}})
    for i in range(n_navaids):
        lat, lon = rng.uniform(la0, la1), rng.uniform(lo0, lo1)
        feats.append({"type": "Feature", "properties": {"name": f"VOR {i:02d}", "type": "navaid"},
                      "geometry": {"type": "Point", "coordinates": [round(float(lon), 5), round(float(lat), 5)]}})
    return {"type": "FeatureCollection", "name": "sample national no-fly zones (synthetic)", "features": feats}


def _kml_poly(ring: list[list[float]]) -> str:
    coords = " ".join(f"{lo},{la},0" for lo, la in ring)
    return f"<Polygon><outerBoundaryIs><LinearRing><coordinates>{coords}</coordinates></LinearRing></outerBoundaryIs></Polygon>"


def kml_sample(seed: int) -> str:
    """Three exclusion polygons (one a MultiGeometry of two), one inclusion area, one pin,
    around (52.0, 10.0)."""
    rng = np.random.default_rng(seed)
    lat, lon = 52.0, 10.0
    marks = []
    for i, (dn, de) in enumerate(((0.02, 0.0), (-0.015, 0.03))):
        marks.append(f"<Placemark><name>No-fly {i}</name>{_kml_poly(_ring(rng, lat + dn, lon + de, 600.0))}</Placemark>")
    multi = _kml_poly(_ring(rng, lat - 0.02, lon - 0.03, 400.0)) + _kml_poly(_ring(rng, lat - 0.02, lon - 0.045, 300.0))
    marks.append(f"<Placemark><name>Twin block</name><MultiGeometry>{multi}</MultiGeometry></Placemark>")
    area = [[lon - 0.08, lat - 0.05], [lon + 0.08, lat - 0.05], [lon + 0.08, lat + 0.05], [lon - 0.08, lat + 0.05], [lon - 0.08, lat - 0.05]]
    marks.append("<Placemark><name>Flying field</name><ExtendedData><Data name=\"role\"><value>inclusion</value></Data>"
                 f"</ExtendedData>{_kml_poly([[round(a, 6), round(b, 6)] for a, b in area])}</Placemark>")
    marks.append(f"<Placemark><name>Take-off pin</name><Point><coordinates>{lon},{lat},0</coordinates></Point></Placemark>")
    body = "\n    ".join(marks)
    return ('<?xml version="1.0" encoding="UTF-8"?>\n<kml xmlns="http://www.opengis.net/kml/2.2">\n  <Document>\n'
            f"    <name>Sample no-fly zones (synthetic)</name>\n    {body}\n  </Document>\n</kml>\n")


def main() -> None:
    (HERE / "nofly_airports_sample.geojson").write_text(json.dumps(national_file(300, 40, 10, seed=15), indent=0) + "\n")
    (HERE / "nofly_zones_sample.kml").write_text(kml_sample(seed=15))


if __name__ == "__main__":
    main()
