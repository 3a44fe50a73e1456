"""The package's architecture, read off the code: the layer diagram of docs/ARCHITECTURE.md,
and size figures (lines of code per layer, the longest function, the deepest nesting) for
the working tree or any git revision, and the import circles and upward imports (both
should be none). It owns the list of layers and how imports are read; tests/test_layers.py
uses the same.

    python scripts/architecture.py                 # draw docs/architecture.png, print figures
    python scripts/architecture.py --rev d6e2994   # also the figures of an older revision
    python scripts/architecture.py --write         # + the changes: docs/results/

``--write`` also measures how many files three everyday changes touch, by making each one
for real in a scratch clone of the checkout's HEAD (:data:`CHANGES`: a logged ground-truth
readout, a terrain type, a shipped controller) and running the tests that must then pass;
scripts/generate_docs.py puts the table it writes into docs/ARCHITECTURE.md.

A module's layer is its subpackage of rover_sim (scene, sim, optics, analysis, studies);
modules at the top level (cli, env, viewer) are the interfaces; before the layout by layer
(a flat rover_sim/), modules are assigned the layer they have now, by name.
"""

from __future__ import annotations

import argparse
import ast
import os
import subprocess
import sys
import tempfile
import textwrap
from collections import Counter
from pathlib import Path
from typing import NamedTuple

import rover_sim  # noqa: F401  (first: it sets the environment mujoco and numpy read on import)

# isort: split

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import FancyArrowPatch, FancyBboxPatch  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
# Bottom to top: a module imports only from its own layer and the ones below it (and from
# smac). The one list of them: tests/test_layers.py reads it from here.
LAYERS = ("scene", "sim", "optics", "analysis", "studies", "interfaces")
ROLES = {
    "scene": "what the world is: scenarios, terrain, ground, the rover model",
    "sim": "physics, sensors, controllers and the closed loop",
    "optics": "the side camera, video, calibration, tracking (cv2, av)",
    "analysis": "optical ground truth, statistics, figures of a run",
    "studies": "output folders, sweeps and their store, comparisons",
    "interfaces": "the CLI, the Python API, the dm_env and Gymnasium environments, the viewer",
}
# Flat modules of older revisions, renamed when they moved into their layer.
RENAMED = {"optics": "imaging", "scenario": "config", "terrain_geometry": "terrain"}


def _files(rev: str | None) -> dict[str, str]:
    """Python sources of rover_sim and smac, path -> text, at ``rev`` (None: the tree)."""
    if rev is None:
        paths = [p for d in ("rover_sim", "smac") for p in (ROOT / d).rglob("*.py")]
        return {str(p.relative_to(ROOT)): p.read_text() for p in paths}
    names = subprocess.run(
        ["git", "-C", str(ROOT), "ls-tree", "-r", "--name-only", rev, "rover_sim", "smac"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    return {
        n: subprocess.run(
            ["git", "-C", str(ROOT), "show", f"{rev}:{n}"], capture_output=True, text=True
        ).stdout
        for n in names
        if n.endswith(".py")
    }


def _current_layers() -> dict[str, str]:
    """Module name -> layer, from the working tree's layout."""
    out = {}
    for path in (ROOT / "rover_sim").rglob("*.py"):
        if path.stem == "__init__":  # a package's layer is its folder's, not by name
            continue
        parts = path.relative_to(ROOT / "rover_sim").with_suffix("").parts
        out[parts[-1]] = parts[0] if len(parts) > 1 else "interfaces"
    return out


def layer_of(path: str, current: dict[str, str]) -> str:
    """The layer of a source file: "smac", a rover_sim layer, or "interfaces"."""
    parts = Path(path).with_suffix("").parts
    if parts[0] == "smac":
        return "smac"
    if len(parts) > 2:
        return parts[1]
    name = RENAMED.get(parts[1], parts[1])
    return current.get(name, "interfaces")


def module_layer(module: str) -> str:
    """The layer of a dotted module name: "smac", a rover_sim layer, or "interfaces" (the
    package's top level)."""
    parts = module.split(".")
    if parts[0] == "smac":
        return "smac"
    return parts[1] if len(parts) > 1 and parts[1] in LAYERS else "interfaces"


def module_name(path: str) -> str:
    """``rover_sim/scene/arena.py`` -> ``rover_sim.scene.arena`` (a package: its name)."""
    parts = list(Path(path).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imports(text: str, module: str, is_package: bool) -> set[str]:
    """Every name ``module`` imports anywhere in its body, at module level or inside a
    function: modules and ``module.attribute`` alike, relative imports resolved."""
    package = module if is_package else module.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1])
                base = f"{base}.{node.module}" if node.module else base
            found.add(base)
            found.update(f"{base}.{alias.name}" for alias in node.names)
    return found


def import_graph(files: dict[str, str]) -> dict[str, set[str]]:
    """Module -> the project modules it imports. ``from a import b`` counts as importing
    the module ``a.b`` when there is one, else ``a``; a package's own ``__init__`` is not
    counted for importing a module inside it (it runs no project code here)."""
    modules = {module_name(p): (p, text) for p, text in files.items()}
    graph: dict[str, set[str]] = {}
    for module, (path, text) in modules.items():
        names = imports(text, module, path.endswith("__init__.py"))
        graph[module] = {name for name in names if name in modules and name != module} - {
            name.rpartition(".")[0] for name in names if name in modules
        }
    return graph


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The import circles: each group of modules that import one another, directly or
    round a loop (the strongly connected components of more than one module, Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                found.append(sorted(group))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(found)


def upward(graph: dict[str, set[str]]) -> list[tuple[str, str]]:
    """(importer, imported) pairs where a rover_sim module imports from a layer above its
    own (smac is below them all)."""
    rank = {layer: k for k, layer in enumerate(("smac", *LAYERS))}
    return sorted(
        (a, b)
        for a, targets in graph.items()
        for b in targets
        if rank[module_layer(b)] > rank[module_layer(a)]
    )


def _nesting(node: ast.AST, depth: int = 0) -> int:
    """The deepest nesting of compound statements below ``node``."""
    blocks = (ast.If, ast.For, ast.While, ast.With, ast.Try, ast.Match, ast.AsyncFor)
    deepest = depth
    for child in ast.iter_child_nodes(node):
        inner = depth + 1 if isinstance(child, blocks) else depth
        deepest = max(deepest, _nesting(child, inner))
    return deepest


def figures(rev: str | None) -> dict:
    """Lines of code per layer (non-blank, non-comment), the longest module (its lines of
    code), the longest function and the deepest nesting, at ``rev``."""
    current = _current_layers()
    loc: Counter[str] = Counter()
    longest, deepest, biggest = ("", 0), ("", 0), ("", 0)
    for path, text in _files(rev).items():
        lines = [ln.strip() for ln in text.splitlines()]
        code = sum(1 for ln in lines if ln and not ln.startswith("#"))
        loc[layer_of(path, current)] += code
        biggest = max(biggest, (path, code), key=lambda w: w[1])
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                where = f"{path}:{node.name}"
                n = node.end_lineno - node.lineno + 1
                longest = max(longest, (where, n), key=lambda w: w[1])
                deepest = max(deepest, (where, _nesting(node)), key=lambda w: w[1])
    return {"loc": loc, "longest": longest, "deepest": deepest, "biggest": biggest}


def layer_edges(files: dict[str, str]) -> Counter[tuple[str, str]]:
    """(importing layer, imported layer) -> number of (module, imported module) pairs."""
    current = _current_layers()
    layer = {module_name(p): layer_of(p, current) for p in files}
    return Counter(
        (layer[a], layer[b])
        for a, targets in import_graph(files).items()
        for b in targets
        if layer[a] != layer[b]
    )


def draw(dest: Path) -> None:
    """The layer diagram: one band per layer with its modules; arrows for the imports
    between layers, with their counts (adjacent layers in the gaps, longer reaches on the
    left); smac as a column on the right, with the imports into it from each layer."""
    files = _files(None)
    current = _current_layers()
    modules: dict[str, list[str]] = {layer: [] for layer in (*LAYERS, "smac")}
    for path in files:
        name = Path(path).stem
        if name != "__init__":
            modules[layer_of(path, current)].append(name)
    edges = layer_edges(files)

    fig, ax = plt.subplots(figsize=(12, 8))
    ax.set_xlim(0.2, 12.4)
    ax.set_ylim(-0.2, 2 * len(LAYERS))
    ax.axis("off")
    x0, x1, height = 2.0, 9.0, 1.4
    low = {layer: 2 * i + 0.2 for i, layer in enumerate(LAYERS)}
    for layer, y in low.items():
        ax.add_patch(FancyBboxPatch((x0, y), x1 - x0, height, "round,pad=0.05", fc="#e8eef7"))
        title = (
            "rover_sim: interfaces (top level)" if layer == "interfaces" else f"rover_sim.{layer}"
        )
        ax.text(x0 + 0.2, y + 1.1, title, fontsize=12, weight="bold", va="center")
        ax.text(x0 + 0.2, y + 0.75, ROLES[layer], fontsize=9, style="italic", va="center")
        listed = textwrap.fill(", ".join(sorted(modules[layer])), 95)  # within the band
        ax.text(x0 + 0.2, y + 0.35, listed, fontsize=9, va="center", linespacing=1.1)
    s0, s1 = 10.0, 12.3
    ax.add_patch(
        FancyBboxPatch(
            (s0, 0.2),
            s1 - s0,
            low["interfaces"] + height - 0.2,
            "round,pad=0.05",
            fc="#eaf5e6",
            ec="#353",
        )
    )
    ax.text(s0 + 0.15, low["interfaces"] + 1.1, "smac", fontsize=12, weight="bold")
    ax.text(
        s0 + 0.15,
        low["interfaces"] + 0.7,
        "the estimator and\ncontroller: numpy,\nscipy, numba;\nno simulator",
        fontsize=9,
        style="italic",
        va="top",
    )
    ax.text(s0 + 0.15, low["scene"] + 0.2, "\n".join(sorted(modules["smac"])), fontsize=9)

    def arrow(start, end, n, rad=0.0, colour="#456"):
        ax.add_patch(
            FancyArrowPatch(
                start,
                end,
                arrowstyle="-|>",
                mutation_scale=12,
                color=colour,
                lw=0.6 + 0.1 * min(n, 20),
                connectionstyle=f"arc3,rad={rad}",
            )
        )

    skips = sorted(
        (e for e in edges if e[1] != "smac" and abs(LAYERS.index(e[0]) - LAYERS.index(e[1])) > 1),
        key=lambda e: LAYERS.index(e[0]),
    )
    for (src, dst), n in sorted(edges.items()):
        up = dst != "smac" and LAYERS.index(dst) > LAYERS.index(src)
        colour = "#c22" if up else "#456"
        if dst == "smac":
            y = low[src] + height / 2
            arrow((x1, y), (s0, y), n)
            ax.text((x1 + s0) / 2, y + 0.08, str(n), fontsize=8, ha="center")
        elif abs(LAYERS.index(src) - LAYERS.index(dst)) == 1:
            x = 5.5
            top, bottom = max(low[src], low[dst]), min(low[src], low[dst]) + height
            ends = ((x, top), (x, bottom)) if not up else ((x, bottom), (x, top))
            arrow(*ends, n, colour=colour)
            ax.text(x + 0.1, (top + bottom) / 2, str(n), fontsize=8, va="center", color=colour)
        else:  # a longer reach: its own lane left of the boxes
            k = skips.index((src, dst))
            out_k = [e for e in skips if e[0] == src].index((src, dst))
            in_k = [e for e in skips if e[1] == dst].index((src, dst))
            ys, yd = low[src] + 0.25 + 0.22 * out_k, low[dst] + 1.15 - 0.22 * in_k
            lane = x0 - 0.25 - 0.17 * k
            ax.plot([x0, lane, lane], [ys, ys, yd], color=colour, lw=0.6 + 0.1 * min(n, 20))
            arrow((lane, yd), (x0, yd), n, colour=colour)
            ax.text(lane + 0.05, ys + 0.03, str(n), fontsize=7, color=colour)
    ax.set_title(
        "Layers of the testbed, read off its imports (scripts/architecture.py). Every arrow "
        "points down (an upward one\nwould be drawn red); its number counts the modules of one "
        "layer importing a module of the other, function-level imports included.",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(dest, dpi=110)
    plt.close(fig)


class Edit(NamedTuple):
    """``text`` put into the file at ``path`` before the first ``anchor`` (after it with
    ``after``; at the end for an empty anchor)."""

    path: str
    anchor: str
    text: str
    after: bool = False


class Change(NamedTuple):
    """An everyday change as a newcomer would make it: its edits, complete (code, its
    test and the docs that list such things), and the tests that must pass after it."""

    name: str
    edits: tuple[Edit, ...]
    tests: tuple[str, ...]


_RAMP = '''@dataclass(frozen=True)
class RampTerrain(Terrain):
    """A slope rising ``height`` over ``length`` from ``x``, then a plateau."""

    type: ClassVar[str] = "ramp"
    height: float = field(default=0.05, metadata={"min": 0.0, "max": 0.3, "doc": "m"})
    length: float = field(default=0.3, metadata={"min": 0.01, "max": 5.0, "doc": "m"})

    def ground_points(self, seed: int = 0) -> np.ndarray:
        return np.array([[self.x, 0.0], [self.x + self.length, self.height]])


'''
_RAMP_TEST = """

def test_ramp():
    from rover_sim.scene import scenario_file
    from rover_sim.sim.simulation import Simulation

    s = scenario_file.load("step_carpet", ["terrain.type=ramp", "terrain.height=0.04"])
    sim = Simulation(s)  # the scene builds
    r = sim.geometry.wheel_radius
    path = WheelCenterPath(sim.ground, r)
    assert path.height(s.terrain.x + 1.0)[0] == pytest.approx(0.04 + r)
"""
_SLOW = """def _slow(scenario: Scenario, sim: Simulation, paths: SidePaths) -> Controller:
    return FixedSpeedController(0.5 * scenario.rover.speed, sim.geometry.wheel_radius)


"""
_SLOW_TEST = """

def test_slow_drives_at_half_speed():
    s = run(scenario_file.load("hill_wood", ["controller.type=slow", "duration=10"]))
    assert 0.1 < s.summary["distance_m"] < 0.2
"""
_READOUT = """    "chassis_vel": Truth(
        "framelinvel", "vel", (names.CHASSIS,), "body", "chassis_vel_true", "m/s"
    ),
"""
_READOUT_TEST = """

def test_chassis_velocity(climb):
    assert climb["chassis_vel_true"][:, 0].mean() > 0.01  # it drives on
"""
CHANGES = (
    Change(
        "a logged ground-truth readout",
        (
            Edit("rover_sim/scene/readouts.py", "TRUTH = {\n", _READOUT, after=True),
            Edit("tests/test_readouts.py", "", _READOUT_TEST),
        ),
        ("tests/test_readouts.py", "tests/test_tidy.py"),
    ),
    Change(
        "a terrain type",
        (
            Edit("rover_sim/scene/terrain.py", "TERRAINS: dict[", _RAMP),
            Edit(
                "rover_sim/scene/terrain.py",
                "        HillTerrain,\n",
                "        RampTerrain,\n",
                True,
            ),
            Edit("tests/test_terrain.py", "", _RAMP_TEST),
            Edit("docs/SPEC.md", "| stones | profile", " | ramp", True),
            Edit("docs/SCENARIOS.md", "| stones | profile", " | ramp", True),
        ),
        ("tests/test_terrain.py", "tests/test_scenario.py"),
    ),
    Change(
        "a shipped controller",
        (
            Edit("rover_sim/sim/controllers.py", "def _smac(", _SLOW),
            Edit(
                "rover_sim/sim/controllers.py",
                '    "fixed": _fixed,\n',
                '    "slow": _slow,\n',
                True,
            ),
            Edit("rover_sim/scene/config.py", 'SHIPPED_CONTROLLERS = ("fixed", ', '"slow", ', True),
            Edit("tests/test_controllers.py", "", _SLOW_TEST),
            Edit(
                "docs/SPEC.md", "Shipped types: `fixed`, ", "`slow` (fixed, at half speed), ", True
            ),
        ),
        (
            "tests/test_controllers.py::test_slow_drives_at_half_speed",
            "tests/test_user_controllers.py",
        ),
    ),
)


def _apply(root: Path, edit: Edit) -> None:
    path = root / edit.path
    text = path.read_text()
    if not edit.anchor:
        path.write_text(text + edit.text)
        return
    at = text.find(edit.anchor)
    if at < 0:
        raise LookupError(f"{edit.path}: no {edit.anchor!r} to edit at (update CHANGES)")
    at += len(edit.anchor) if edit.after else 0
    path.write_text(text[:at] + edit.text + text[at:])


def measure(change: Change, rev: str) -> dict:
    """``change`` made in a scratch clone at ``rev``: the files it touched and whether the
    tests then passed."""
    with tempfile.TemporaryDirectory(prefix="architecture-") as tmp:
        clone = Path(tmp) / "clone"
        subprocess.run(["git", "clone", "-q", "--no-checkout", str(ROOT), str(clone)], check=True)
        subprocess.run(["git", "-C", str(clone), "checkout", "-q", rev], check=True)
        for edit in change.edits:
            _apply(clone, edit)
        touched = subprocess.run(
            ["git", "-C", str(clone), "diff", "--name-only"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.split()
        env = {**os.environ, "PYTHONPATH": str(clone)}
        command = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-p"]
        command += ["no:xdist", *change.tests]
        tests = subprocess.run(command, cwd=clone, env=env, capture_output=True, text=True)
        if tests.returncode:
            print(f"{change.name}: its tests failed\n{tests.stdout[-3000:]}", file=sys.stderr)
    return {"change": change.name, "files": touched, "passed": tests.returncode == 0}


def _head() -> str:
    return subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()


def table(f: dict, graph: dict[str, set[str]], changes: list[dict], rev: str) -> str:
    """docs/results/architecture.md: the figures of issue 23; the changes made at ``rev``."""
    readme = len((ROOT / "README.md").read_text().splitlines())
    rows = [
        ("README lines", str(readme)),
        ("import circles", str(len(circles(graph)))),
        ("upward imports", str(len(upward(graph)))),
        ("lines of code (smac, rover_sim)", str(sum(f["loc"].values()))),
        ("longest module (lines of code)", f"`{f['biggest'][0]}` ({f['biggest'][1]})"),
        ("longest function (lines)", f"`{f['longest'][0]}` ({f['longest'][1]})"),
        ("deepest nesting (levels)", f"`{f['deepest'][0]}` ({f['deepest'][1]})"),
    ]
    for c in changes:
        ok = "" if c["passed"] else " (its tests FAILED)"
        files = ", ".join(f"`{n}`" for n in c["files"])
        rows.append((f"files {c['change']} touches", f"{len(c['files'])}: {files}{ok}"))
    lines = [f"Measured at {rev} by `python scripts/architecture.py --write`.", ""]
    lines += ["| figure | value |", "|---|---|"]
    lines += [f"| {a} | {b} |" for a, b in rows]
    return "\n".join(lines) + "\n"


def _print(rev: str | None, f: dict) -> None:
    print(f"## {rev or 'working tree'}")
    graph = import_graph(_files(rev))
    print(f"  import circles: {len(circles(graph))} {circles(graph)}")
    print(f"  upward imports: {len(upward(graph))} {upward(graph)}")
    for layer in ("smac", *LAYERS):
        print(f"  {layer:11s} {f['loc'][layer]:6d} lines")
    print(f"  total       {sum(f['loc'].values()):6d} lines")
    print(f"  longest module:   {f['biggest'][0]} ({f['biggest'][1]} lines of code)")
    print(f"  longest function: {f['longest'][0]} ({f['longest'][1]} lines)")
    print(f"  deepest nesting:  {f['deepest'][0]} ({f['deepest'][1]} levels)")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rev", action="append", default=[], help="also measure a revision")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "architecture.png")
    parser.add_argument(
        "--write", action="store_true", help="measure the changes; write docs/results/"
    )
    args = parser.parse_args(argv)
    for rev in args.rev:
        _print(rev, figures(rev))
    f = figures(None)
    _print(None, f)
    draw(args.out)
    print(f"wrote {args.out}")
    if args.write:
        rev = _head()
        changes = [measure(c, rev) for c in CHANGES]
        dest = ROOT / "docs" / "results" / "architecture.md"
        dest.write_text(table(f, import_graph(_files(None)), changes, rev))
        print(dest.read_text(), end="")
        print(f"wrote {dest}")
        return 0 if all(c["passed"] for c in changes) else 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
