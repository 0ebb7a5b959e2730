"""Team planning: fields split among N vehicles so that the longest mission is short (ch. 5).

One module per step, each importing only modules before it in this list: `chi` (the thesis's
cost χ, Definition 5.2.1), `assign` (cells to launch points, bottleneck-optimal), `cutter`
(cutting a cell in two by chords of its outline), `initial` (the area-balanced initial split),
`pairwise` (re-cutting pairs of neighbours to lower the larger cost, Algorithms 4-7),
`route_model` (a cell's route length estimated from its lanes, fitted to planned routes),
`routes` (real routes of cells, cached and planned in worker processes), `refine` (the real-
route refinement), `plan` (`plan_team`: split, plan and refine one field) and `fields`
(`plan_team_fields`: several fields shared out in pieces). Cells are single Polygons, exterior
counter-clockwise; a cell may enclose holes of the field or be notched by holes that a cut
passed through. Everything is deterministic: the same geometry and options give the same cells
and routes.
"""

from planner.team.assign import assign, assign_matrix
from planner.team.chi import ChiTerms, chi, chi_terms
from planner.team.fields import FieldsTeamPlan, plan_team_fields
from planner.team.initial import initial_split
from planner.team.pairwise import SEARCHES, TeamSplit, anchors, team_split
from planner.team.plan import TeamPlan, plan_team
from planner.team.refine import refine_by_routes
from planner.team.routes import cell_options, plan_cells, strands

__all__ = [
    "SEARCHES",
    "ChiTerms",
    "FieldsTeamPlan",
    "TeamPlan",
    "TeamSplit",
    "anchors",
    "assign",
    "assign_matrix",
    "cell_options",
    "chi",
    "chi_terms",
    "initial_split",
    "plan_cells",
    "plan_team",
    "plan_team_fields",
    "refine_by_routes",
    "strands",
    "team_split",
]
