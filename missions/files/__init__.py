"""The files operators load: missions as QGroundControl .plan and Mission Planner .waypoints
(`mission`), drawings of a plan as GeoJSON and KML (`drawing`), and atomic output (`atomic`).
They only serialise: every figure they write is computed where the mission is built."""
