"""pneumactl: design, simulate, run and analyse controllers for pneumatic servo rigs.

Implements Zhu, *Control of pneumatic systems for free space and interaction tasks*.
Everything inside the package is SI; units appear only at the edges (recipes, CLI, logs).
"""

__version__ = "0.2.0"
