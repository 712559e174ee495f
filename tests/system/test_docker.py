"""docker/Dockerfile, .dockerignore and the pins of the real-ROS path, checked with no Docker
engine: Docker's own Dockerfile parser (the `dockerfile` package wraps BuildKit's) and
hadolint read the Dockerfile, and .dockerignore is matched by the rules of Docker's pattern
matcher. What the checks hold the recipe to: colcon runs on the virtualenv's interpreter,
pip keeps the distribution's numpy, rosdep installs the package.xml keys, and every file the
image copies is in the build context."""

from __future__ import annotations

import posixpath
import re
import subprocess
import sys
from pathlib import Path

import dockerfile
import pytest
from test_packaging import ROSDEP_KEYS, ROSDEP_NOBLE

ROOT = Path(__file__).resolve().parents[2]
DOCKER = ROOT / 'docker'
sys.path.insert(0, str(DOCKER))
import drop_pins  # noqa: E402

VENV = '/opt/venv'


def instructions() -> list[dockerfile.Command]:
    return list(dockerfile.parse_file(str(DOCKER / 'Dockerfile')))


def run_steps() -> list[list[str]]:
    """Each RUN instruction as its `&&`-separated shell commands, whitespace squeezed."""
    return [[' '.join(part.split()) for part in c.value[0].split('&&')]
            for c in instructions() if c.cmd == 'RUN']


def step_index(pattern: str) -> int:
    """The index of the one RUN instruction with a command matching `pattern`."""
    found = [i for i, step in enumerate(run_steps()) if any(re.search(pattern, c) for c in step)]
    assert len(found) == 1, f'{pattern!r} in RUN instructions {found}'
    return found[0]


def command(pattern: str) -> str:
    (cmd,) = [c for c in run_steps()[step_index(pattern)] if re.search(pattern, c)]
    return cmd


def test_hadolint_finds_nothing():
    hadolint = Path(sys.executable).with_name('hadolint')
    proc = subprocess.run([str(hadolint), '--no-color', str(DOCKER / 'Dockerfile')],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and proc.stdout == '', proc.stdout + proc.stderr


def test_colcon_runs_on_the_virtualenvs_interpreter():
    """/usr/bin/colcon (#!/usr/bin/python3) would write #!/usr/bin/python3 into the installed
    executables, which then cannot import the virtualenv's torch and numba."""
    assert command(r'python3 -m venv') == f'python3 -m venv --system-site-packages {VENV}'
    build = command(r'colcon build').split()
    assert build[0] == f'{VENV}/bin/python3' and build[1].endswith('/colcon'), build
    assert build[2] == 'build'
    # ... and the build stops unless the #! line is that interpreter
    assert any(re.fullmatch(rf"head -n 1 install/omni_sim/lib/omni_sim/sim_node \| "
                            rf"grep -qx '#!{re.escape(build[0])}'", c)
               for c in run_steps()[step_index(r'colcon build')])


def test_the_image_compiles_the_simulators_kernels_after_the_build_as_make_does():
    """The numba cache `make` fills when it installs .venv: in the image it is filled by the
    same module, in the build's RUN step, after the workspace is sourced (so that it is the
    installed omni_sim whose kernels are cached)."""
    step = run_steps()[step_index(r'colcon build')]
    make = (ROOT / 'Makefile').read_text()
    assert re.search(r'^\t\$\(PY\) -m omni_sim\.compile_kernels\b', make, re.M), \
        'make no longer runs it'
    sourced = step.index('. install/setup.bash')
    assert step.index('python3 -m omni_sim.compile_kernels') > sourced, step


def test_pip_installs_the_requirements_with_the_distributions_numpy():
    make_req = command(r'drop_pins\.py \S+ requirements\.txt').split()
    make_con = command(r'drop_pins\.py \S+ constraints\.txt').split()
    assert make_req[2] == make_con[2] == 'constraints-jazzy.txt'
    install = command(r'pip install .* -r ').split()
    assert install[install.index('-r') + 1] == make_req[-1]
    constraints = [install[i + 1] for i, a in enumerate(install) if a == '-c']
    assert constraints == [make_con[-1], 'constraints-jazzy.txt']
    assert [a for a in install if a.startswith('torch==')] == ['torch==2.13.0+cpu']
    # the build stops if numpy came from pip rather than the distribution
    assert "numpy.__file__.startswith('/usr/lib/python3/')" in command(r'import numpy')
    # ... and every later pip run keeps the same pins
    env = {c.value[i]: c.value[i + 1] for c in instructions() if c.cmd == 'ENV'
           for i in range(0, len(c.value), 2)}
    assert env['PIP_CONSTRAINT'].strip('"').split() == [
        f'/opt/omni/{make_con[-1]}', '/opt/omni/constraints-jazzy.txt']


def test_drop_pins_leaves_the_overridden_pins_to_the_constraints_file():
    overrides = DOCKER / 'constraints-jazzy.txt'
    pinned = {drop_pins.requirement_name(line) for line in drop_pins.requirement_lines(overrides)}
    assert 'numpy' in pinned
    requirements = drop_pins.requirement_lines(ROOT / 'requirements.txt')
    kept = drop_pins.dropped(overrides, [ROOT / 'requirements.txt'])
    assert kept == [r for r in requirements if drop_pins.requirement_name(r) not in pinned]
    assert 'numpy==2.4.6' in requirements and not any(k.startswith('numpy') for k in kept)
    # -r includes are followed: requirements-dev.txt pulls requirements.txt in
    dev = drop_pins.dropped(overrides, [ROOT / 'requirements-dev.txt'])
    assert set(kept) <= set(dev) and 'pytest==9.2.0' in dev
    assert drop_pins.canonical('Mcap_ROS2.support') == 'mcap-ros2-support'


def test_rosdep_installs_the_package_xml_keys_after_pip_and_before_colcon():
    rosdep = command(r'rosdep install').split()
    assert rosdep[:7] == ['PIP_BREAK_SYSTEM_PACKAGES=1', 'rosdep', 'install', '--from-paths',
                          'src', '--ignore-src', '-y']
    step = run_steps()[step_index(r'rosdep install')]
    assert step[0] == 'apt-get update' and step[1].startswith('rosdep update')
    # after the pinned pip install, so that rosdep finds the pip keys installed; after the
    # sources are copied to src; before colcon builds them
    order = [step_index(r'pip install .* -r '), step_index(r'rosdep install'),
             step_index(r'colcon build')]
    assert order == sorted(order)
    copies = [c for c in instructions() if c.cmd in ('COPY', 'RUN', 'WORKDIR')]
    at = [i for i, c in enumerate(copies) if c.cmd == 'COPY' and c.value == ('ros_ws/src', 'src')]
    rosdep_at = [i for i, c in enumerate(copies) if 'rosdep install' in c.value[0]]
    assert at and at[0] < rosdep_at[0]
    # only the keys the virtualenv holds are skipped: apt builds of pinned Python packages
    skipped = rosdep[rosdep.index('--skip-keys') + 1].strip('"').split()
    pinned = re.findall(r'^([\w-]+)==', (ROOT / 'requirements.txt').read_text(), re.M)
    module_of = {key: module for module, key in ROSDEP_KEYS.items()}
    for key in skipped:
        assert ROSDEP_NOBLE[key][0] == 'apt' and module_of[key] in pinned, key


def test_entrypoint_is_executable_and_sources_the_built_workspace():
    entrypoint = DOCKER / 'entrypoint.sh'
    mode = subprocess.run(['git', 'ls-files', '-s', str(entrypoint)], cwd=ROOT,
                          capture_output=True, text=True).stdout.split()[0]
    assert mode == '100755'  # COPY keeps the mode; ENTRYPOINT runs the file itself
    assert subprocess.run(['bash', '-n', str(entrypoint)]).returncode == 0
    workdir = [c.value[0] for c in instructions() if c.cmd == 'WORKDIR'][-1]
    text = entrypoint.read_text()
    assert 'source /opt/ros/jazzy/setup.bash' in text
    assert f'source {workdir}/install/setup.bash' in text
    (entry,) = [c for c in instructions() if c.cmd == 'ENTRYPOINT']
    assert entry.json and entry.value == ('/entrypoint.sh',)


# --- .dockerignore, by the rules of Docker's pattern matcher ---------------------------------
# A port of moby/patternmatcher (patternmatcher.go: Pattern.compile, Pattern.match,
# MatchesOrParentMatches; ignorefile/ignorefile.go: ReadAll), which BuildKit applies to the
# build context.


def read_dockerignore(path: Path) -> list[tuple[bool, str]]:
    """(exclusion, cleaned pattern) per line: comments and blank lines skipped, whitespace
    trimmed, path cleaned, a leading / removed."""
    patterns = []
    for line in path.read_text().lstrip('\ufeff').splitlines():
        if line.startswith('#') or not line.strip():
            continue
        line = line.strip()
        exclusion = line.startswith('!')
        pattern = posixpath.normpath(line[1:].strip() if exclusion else line)
        if len(pattern) > 1 and pattern.startswith('/'):
            pattern = pattern[1:]
        patterns.append((exclusion, pattern))
    return patterns


def compile_pattern(pattern: str):
    """A predicate on a slash-separated path: exact, prefix (`dir/**`), suffix (`**/name`) or
    regular-expression match, as patternmatcher decides."""
    regex, kind, pos = '^', 'exact', 0
    for i in range(len(pattern)):
        if pos >= len(pattern):
            break
        ch = pattern[pos]
        pos += 1
        if ch == '*':
            if pos < len(pattern) and pattern[pos] == '*':
                pos += 1
                if pos < len(pattern) and pattern[pos] == '/':
                    pos += 1
                if pos == len(pattern):
                    if kind == 'exact':
                        kind = 'prefix'
                    else:
                        regex, kind = regex + '.*', 'regexp'
                else:
                    regex, kind = regex + '(.*/)?', 'regexp'
                if i == 0:
                    kind = 'suffix'
            else:
                regex, kind = regex + '[^/]*', 'regexp'
        elif ch == '?':
            regex, kind = regex + '[^/]', 'regexp'
        elif ch in '.+()|{}$':
            regex += '\\' + ch
        elif ch == '\\':
            if pos < len(pattern):
                regex, kind, pos = regex + '\\' + pattern[pos], 'regexp', pos + 1
            else:
                regex += '\\\\'
        elif ch in '[]':
            regex, kind = regex + ch, 'regexp'
        else:
            regex += ch
    if kind == 'exact':
        return lambda path: path == pattern
    if kind == 'prefix':
        return lambda path: path.startswith(pattern[:-2])
    if kind == 'suffix':
        suffix = pattern[2:]
        return lambda path: path.endswith(suffix) or (suffix[:1] == '/' and path == suffix[1:])
    compiled = re.compile(regex + '$')
    return lambda path: compiled.match(path) is not None


def excluded(patterns: list[tuple[bool, str]], path: str) -> bool:
    """Whether `path` (relative to the context root) is left out of the build context: the
    last pattern matching it or one of its parent directories decides."""
    parents = path.split('/')[:-1]
    matched = False
    for exclusion, pattern in patterns:
        if exclusion != matched:
            continue
        match = compile_pattern(pattern)
        if match(path) or any(match('/'.join(parents[:i + 1])) for i in range(len(parents))):
            matched = not exclusion
    return matched


@pytest.mark.parametrize('pattern, path, expected', [
    # cases of moby/patternmatcher's TestMatches
    ('**', 'dir/file', True), ('dir/**', 'dir/dir2/file', True), ('**/dir', 'dir/file', True),
    ('**/dir2/*', 'dir/dir2/file', True), ('**file', 'dir/dir/file', True),
    ('**/**/*.txt2', 'dir/dir/file.txt', False), ('**/*.txt', 'file.txt', True),
    ('a**/*.txt', 'a/dir/dir/file.txt', True), ('a/*.txt', 'a/dir/file.txt', False),
    ('a[b-d]e', 'ace', True), ('a[^b-d]e', 'aze', True), ('.*', 'foo', False),
    ('abc.def', 'abcZdef', False), ('abc?def', 'abcZdef', True), ('abc/**', 'abc', False),
    ('**/foo/bar', 'dir/dir2/foo/bar', True),
    # patterns are anchored at the context root, unlike .gitignore's
    ('.venv', '.venv/bin/python', True), ('.venv', 'ros_ws/.venv/bin/python', False),
])
def test_dockerignore_matcher_follows_dockers_rules(pattern, path, expected):
    assert excluded([(False, pattern)], path) is expected
    assert excluded([(False, pattern), (True, path)], path) is False  # `!path` takes it back


def tracked_files(path: str) -> list[str]:
    out = subprocess.run(['git', 'ls-files', '--', path], cwd=ROOT, capture_output=True,
                         text=True, check=True).stdout.split()
    assert out, path
    return out


def test_every_file_the_image_copies_is_in_the_build_context():
    patterns = read_dockerignore(ROOT / '.dockerignore')
    sources = [src for c in instructions() if c.cmd == 'COPY' for src in c.value[:-1]]
    assert 'ros_ws/src' in sources and 'requirements.txt' in sources
    for src in sources:
        left_out = [f for f in tracked_files(src) if excluded(patterns, f)]
        assert not left_out, f'.dockerignore leaves out {left_out[:5]} that COPY {src} needs'


@pytest.mark.parametrize('path', [
    '.venv/bin/python', '.venv-np126/bin/python', '.git/HEAD', 'ros_ws/build/omni_sim/x',
    'ros_ws/install/setup.bash', 'ros_ws/log/latest', 'runs/demo/run.mcap', 'docker/bags/run.mcap',
    'ros_ws/src/omni_sim/omni_sim/__pycache__/sim_node.cpython-312.pyc',
    'ros_ws/src/omni_sim/omni_sim.egg-info/PKG-INFO', '.pytest_cache/v/x',
    # the records of the experiments and the studies (24 MB): nothing in the image reads them
    'experiments/general_tracker/exp-none/suite.png', 'studies/results/standstill/study.json',
])
def test_dockerignore_leaves_local_environments_and_outputs_out(path):
    assert excluded(read_dockerignore(ROOT / '.dockerignore'), path)
