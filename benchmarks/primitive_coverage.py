"""Model quality report: per arm and link, the share of mesh vertices inside that link's
collision primitives and the largest protrusion. Reads the reference meshes (test data)
from ../shared/meshes/davinci (or the folder given as the first argument).

Usage: python benchmarks/primitive_coverage.py [mesh_dir]
"""

import sys
from pathlib import Path

import uaibot_davinci as ud
from uaibot_davinci.robots.coverage import link_coverage

ROOT = Path(__file__).resolve().parents[1]
mesh_dir = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT.parent / "shared/meshes/davinci"
davinci = ud.create_davinci()
worst_all = 0.0
for i, arm in enumerate(davinci.arms):
    print(f"arm {i} ({arm.n} joints, {arm.n_primitives} primitives)")
    print("  link  vertices  inside  max protrusion")
    for c in link_coverage(arm, mesh_dir):
        print(f"  {c.link:4d}  {c.n_vertices:8d}  {100 * c.inside:5.1f}%  {100 * c.max_protrusion:6.2f} cm")
        worst_all = max(worst_all, c.max_protrusion)
print(f"largest protrusion over all arms: {100 * worst_all:.2f} cm")
