"""Planning: frontiers, viewpoints, paths and the decision step (docs/method.md section 4).

- :mod:`explorer.planning.frontiers`: frontier cells and their 8-connected clusters;
- :mod:`explorer.planning.paths`: inflation, the Dijkstra cost field, A*, line of sight;
- :mod:`explorer.planning.goal`: the goal rule, which the planner and the analysis share;
- :mod:`explorer.planning.decision`: one decision step, a pure function of map and pose.
"""

from explorer.planning.decision import Decision, decide
from explorer.planning.frontiers import detect_frontiers
from explorer.planning.goal import GoalChoice, best_viewpoints, choose_goal
from explorer.planning.paths import astar, distance_field, inflate, sees_any, shortcut_path

__all__ = [
    "Decision",
    "GoalChoice",
    "astar",
    "best_viewpoints",
    "choose_goal",
    "decide",
    "detect_frontiers",
    "distance_field",
    "inflate",
    "sees_any",
    "shortcut_path",
]
