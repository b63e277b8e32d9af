"""Every shell, Python and YAML code block of README.md and docs/ works as written.

Issue 24 item 3: the README's campaign spec failed as written. Each block is found here
by its text (a new block without a rule fails :func:`test_every_block_has_a_rule`), then:

* blocks that finish within a minute are **run** as written (``railvib_predict``; a
  ``railvib_launch`` with ``--real-time-factor 0`` and a finite ``--passes``, in this test's
  ROS domain; the Python examples; the campaign spec through the loader and expansion),
  from a copy of the repository's ``config/`` in a temporary directory (relative paths as
  in the README);
* blocks that run forever or for minutes (a live graph, a bridge, a recorder, a 600 s
  site, a campaign of 600 items, the reports, installations) are **checked**: the
  program is an installed console script (or a named tool), every option it uses is one
  the program declares, and its scenario (``--params-file``, a config argument) and
  ``--set``/``-p`` values validate.
"""

import ast
import importlib.util
import os
import re
import shlex
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
DOCS = [REPO_ROOT / "README.md", *sorted((REPO_ROOT / "docs").glob("*.md"))]
SCRIPTS = tomllib.loads((REPO_ROOT / "pyproject.toml").read_text())["project"]["scripts"]
EXTRAS = set(tomllib.loads((REPO_ROOT / "pyproject.toml").read_text())["project"][
    "optional-dependencies"])
IN_CI = os.environ.get("CI", "").strip().lower() in ("1", "true", "yes")
ROS_AVAILABLE = importlib.util.find_spec("rclpy") is not None
_FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.S | re.M)
# tools a block may use beside the console scripts (checked, not run)
_TOOLS = {"python3", "python", "pip", "pytest", "mkdir", "cd", "source", "colcon", "ros2",
          "export", "git", ".", "cp", "dask"}


def _blocks():
    out = []
    for path in DOCS:
        text = path.read_text(encoding="utf-8")
        for m in _FENCE.finditer(text):
            line = text[:m.start()].count("\n") + 1
            out.append((f"{path.relative_to(REPO_ROOT)}:{line}", m.group(1), m.group(2)))
    return out


BLOCKS = _blocks()
SHELL = [b for b in BLOCKS if b[1] in ("bash", "sh", "shell")]
PYTHON = [b for b in BLOCKS if b[1] == "python"]
YAML = [b for b in BLOCKS if b[1] == "yaml"]


def _ids(blocks):
    return [b[0] for b in blocks]


def test_every_block_has_a_rule():
    # an untyped block is output or a tree listing; every typed block is one of these
    assert {b[1] for b in BLOCKS} <= {"", "bash", "python", "yaml"}
    assert SHELL and PYTHON and YAML


def _commands(block):
    """Return the shell commands of a block: comments dropped, ``&&``-chains split."""
    cmds = []
    for line in block.replace("\\\n", " ").splitlines():
        words = shlex.split(line, comments=True)
        cmd = []
        for w in words:
            if w in ("&&", ";", "||"):
                if cmd:
                    cmds.append(cmd)
                cmd = []
            else:
                cmd.append(w)
        if cmd:
            cmds.append(cmd)
    return cmds


def _help(*words):
    r = subprocess.run([str(Path(sys.executable).parent / words[0]), *words[1:], "--help"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, (words, r.stderr)
    return r.stdout


_HELP = {}


def _options_declared(name, args):
    """Every ``--option`` in ``args`` is in ``name --help`` (before ``--ros-args``).

    A program with subcommands (``railvib_study {table4,validation}``) is asked for the
    subcommand's own help, which declares its options.
    """
    text = _HELP.setdefault((name,), _help(name))
    sub = re.search(r"^usage: \S+ .*?\{([\w,-]+)\}", text, re.S)
    if sub and args and args[0] in sub.group(1).split(","):
        text = _HELP.setdefault((name, args[0]), _help(name, args[0]))
    own = args[:args.index("--ros-args")] if "--ros-args" in args else args
    for a in own:
        if a.startswith("-") and a != "-":
            opt = a.split("=", 1)[0]
            assert re.search(rf"(^|[\s,\[]){re.escape(opt)}\b", text), (name, opt)


def _check_scenario(args, cwd):
    """Validate the scenario a launcher/site/predict line names, with its overrides."""
    from railvib_ros import config
    from railvib_ros.cli.predict import parse_overrides
    from railvib_ros.nodes import launch
    name = None
    if "--params-file" in args:
        name = args[args.index("--params-file") + 1]
    elif args and not args[0].startswith("-"):
        name = args[0]
    if name is not None and (cwd / name).exists():
        name = str(cwd / name)
    sets = [args[i + 1] for i, a in enumerate(args) if a == "--set"]
    overrides = parse_overrides(sets)
    if "--ros-args" in args:
        ros = args[args.index("--ros-args") + 1:]
        overrides.update(launch.ros_parameter_overrides(ros))
    config.load_scenario(name, overrides or None)


@pytest.fixture
def workdir(tmp_path):
    shutil.copytree(REPO_ROOT / "config", tmp_path / "config")
    (tmp_path / "docs").mkdir()
    return tmp_path


# lines run as written (they finish in seconds to a minute): a prediction, and a launcher
# with a finite number of pass-bys at no pacing; everything else is checked
def _runs(cmd):
    if cmd[0] == "railvib_predict":
        return True
    if cmd[0] != "railvib_launch" or "--ros-args" in cmd:
        return False
    opts = dict(zip(cmd[1::2], cmd[2::2]))
    return opts.get("--real-time-factor") == "0" and opts.get("--passes", "1") != "0"


def _run_line(where, cmd, cwd, env):
    """Run one console-script line as written (a prediction without plots or progress)."""
    prog, args = cmd[0], cmd[1:]
    if prog == "railvib_predict":
        args = [*args, "--no-plots", "--quiet"]
    elif not ROS_AVAILABLE and not IN_CI:
        pytest.skip("rclpy is not installed (railvib_launch runs the node graph)")
    exe = str(Path(sys.executable).parent / prog)
    r = subprocess.run([exe, *args], cwd=cwd, env=env, capture_output=True, text=True,
                       timeout=600, stdin=subprocess.DEVNULL)
    assert r.returncode == 0, (where, cmd, r.stdout[-2000:], r.stderr[-4000:])


@pytest.mark.slow
@pytest.mark.parametrize("where, lang, block", SHELL, ids=_ids(SHELL))
def test_shell_block(where, lang, block, workdir, ros_env):
    for cmd in _commands(block):
        prog, args = cmd[0], cmd[1:]
        if prog in SCRIPTS:
            _options_declared(prog, args)
            if prog in ("railvib_launch", "railvib_predict", "railvib_site"):
                _check_scenario(args if prog != "railvib_launch" else args, workdir)
            if prog == "railvib_launch" and "--ros-args" in args:
                from railvib_ros.nodes._run import check_ros_args
                assert check_ros_args(args[args.index("--ros-args") + 1:]) is None, cmd
            if _runs(cmd):
                _run_line(where, cmd, workdir, ros_env)
            continue
        assert prog in _TOOLS, (where, prog)
        if prog == "pip":
            # the extras a pip line names exist
            for a in args:
                m = re.fullmatch(r"'?\.\[([a-z,]+)\]'?", a)
                if m:
                    assert set(m.group(1).split(",")) <= EXTRAS, (where, a)


@pytest.mark.slow
@pytest.mark.parametrize("where, lang, block", PYTHON, ids=_ids(PYTHON))
def test_python_block(where, lang, block, workdir, monkeypatch):
    if where.startswith("docs/architecture.md"):
        # the API contract: a listing of signatures and results (``f(x) -> y``), not a
        # program; its imports are real, each statement as written
        imports = _import_statements(block)
        assert len(imports) >= 10, imports
        for stmt in imports:
            exec(compile(ast.parse(stmt), where, "exec"), {})
        return
    tree = ast.parse(block)             # every other block is valid Python
    monkeypatch.chdir(workdir)
    # blocks continue one another (``result`` of the first is used by the next): the
    # file's earlier blocks run first when this one is selected alone (``-k``)
    doc = where.split(":")[0]
    ns, done = _PY_NS.setdefault(doc, ({}, set()))
    for w, _, b in PYTHON:
        if w == where:
            break
        if w.split(":")[0] == doc and w not in done:
            exec(compile(ast.parse(b), w, "exec"), ns)
            done.add(w)
    exec(compile(tree, where, "exec"), ns)
    done.add(where)


_PY_NS = {}


def _import_statements(block):
    """Return the ``import``/``from … import`` statements of a listing (continuations joined)."""
    out, cur = [], None
    for line in block.splitlines():
        code = line.split("#", 1)[0].rstrip()
        if cur is None and re.match(r"(from|import) ", code):
            cur = code
        elif cur is not None:
            cur += " " + code.strip()
        if cur is not None and cur.count("(") == cur.count(")"):
            out.append(cur)
            cur = None
    return out


@pytest.mark.parametrize("where, lang, block", YAML, ids=_ids(YAML))
def test_yaml_block(where, lang, block, tmp_path):
    # the one YAML block is the README's campaign spec: loaded and expanded as written
    # (PyYAML's YAML 1.1 read its 1.0e8 as a string, refused as a distribution parameter)
    from railvib_ros.campaign import items as campaign
    assert "random:" in block or "grid:" in block, where
    f = tmp_path / "spec.yaml"
    f.write_text(block, encoding="utf-8")
    items, _ = campaign.expand(campaign.load_spec(f))
    assert items
    for it in items:
        for name, value in it.labels:
            assert isinstance(value, (int, float)), (name, value)
