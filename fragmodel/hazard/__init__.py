"""Hazard studies: from a detonation's fragment field to in-flight and ground densities of
hazardous fragments and the hazardous fragment distance (issue 22; docs/hazard.md)."""
