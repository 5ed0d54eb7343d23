"""The paper's planner: guided function Φ (objective), constrained ABC (cabc), the region-limited agent (planner)."""
