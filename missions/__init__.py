"""swathwing's missions: planned routes made into MAVLink missions, files, uploads and previews.

One subpackage per concern; arrows point down only:

- `errors`, `item`: the error family and the mission item (the bottom floor);
- `aircraft/`: vehicles, cameras, profiles;
- `build/`: turn geometry, mission items and sorties, the DESIGN.md checks;
- `files/`: .plan, .waypoints, GeoJSON, KML, atomic output;
- `link/`: the MAVLink wire contract, readback rules, upload backends, stand-in autopilots;
- `preview/`: one scene drawn as PNG and HTML;
- `flight/`: PX4 SITL runs and flight logs (what was flown and imaged);
- `job`: a planning job from the field to the output directory;
- `cli/`: parsing and printing.
"""
