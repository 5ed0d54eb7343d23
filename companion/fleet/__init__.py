"""The fleet: several vehicles flown by one companion (issue 13)."""
