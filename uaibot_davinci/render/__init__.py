"""Rendering: animations as one self-contained HTML page, and plotly figures of a control run.

- :class:`Simulation` / :class:`Frame` (``scene.py``): the robot's collision primitives (or its
  meshes), obstacles and frames over time; poses are computed in Python from our kinematics,
  the page (three.js from the installed ``trimesh``, viewer in ``uaibot_davinci/assets/``)
  only places bodies. ``save`` writes one offline file; ``_repr_html_`` shows it in Jupyter.
- :func:`result_figures` / :func:`save_figures` (``figures.py``): task error, distances,
  joints, constraint rows and timing per step, saved to one offline HTML;
  :func:`notebook_figures` makes a notebook's figures render in nbconvert HTML too, offline.
- :func:`load_scene_data` / :func:`body_poses`: read the scene back from a saved page.
- overlays (:mod:`.overlays`): :meth:`Simulation.add_path` / :meth:`Simulation.add_points`
  draw static polylines and markers; a recorded run's escapes from local minima are drawn
  (planned tool-tip path, waypoints, spans under the time slider); ``show_rcm=True`` draws
  each arm's remote centre and instrument shaft.

The rendering layer imports nothing of :mod:`uaibot_davinci.control`: it reads a control
result by its fields (:mod:`.results` writes the protocol down), and draws any primitive whose
``shape_name`` :mod:`.shapes` knows (:func:`~.shapes.register_shape` adds one).
"""

from ._encoding import body_poses, load_scene_data
from .figures import notebook_figures, result_figures, save_figures
from .scene import Frame, Simulation

__all__ = ["Simulation", "Frame", "result_figures", "save_figures", "notebook_figures",
           "load_scene_data", "body_poses"]
