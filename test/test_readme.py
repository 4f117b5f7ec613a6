"""
The README and doc/ hold to the code: tables that render, the two commands first, links that land.

Pure (no ROS). Markdown is read as GitHub renders it: a table is a run of lines starting with
``|`` outside code fences, its second line the separator; a blank line ends it, so rows after a
blank line form a table of their own without a header. Headings' anchors follow GitHub's rule
(lowercase, punctuation dropped, spaces to hyphens). The claims checked against the code are
the ones that went stale before: numbers quoted from constants, class names, the node list,
the base-parameter count.
"""

import ast
import functools
import itertools
import pathlib
import re

from arm_kinematics import bringup
import pytest

REPO = pathlib.Path(__file__).resolve().parent.parent
README = REPO / 'README.md'
DOCS = (README, REPO / 'doc' / 'derivation.md', REPO / 'doc' / 'benchmarks.md')
PACKAGE = REPO / 'arm_kinematics'
INTERFACES = REPO / 'arm_kinematics_interfaces'
SEPARATOR = re.compile(r'^\|(\s*:?-+:?\s*\|)+\s*$')
CELL_SPLIT = re.compile(r'(?<!\\)\|')
LINK = re.compile(r'\]\(([^)\s]+)\)')
CODE_SPAN = re.compile(r'`([^`\n]+)`')
# Top-level directories whose paths, quoted in backticks, must exist.
REPO_DIRS = ('arm_kinematics', 'arm_kinematics_interfaces', 'bench', 'config', 'doc', 'launch',
             'msg_examples', 'requirements', 'rviz', 'test', 'tools')
# CamelCase names quoted in the docs that are not ours: rclpy's, message types, tools'.
EXTERNAL_NAMES = frozenset({
    'EventsExecutor', 'SingleThreadedExecutor', 'JointState', 'JointTrajectory', 'PoseStamped',
    'RobotModel', 'DiagnosticArray', 'PointStamped', 'KeyboardInterrupt', 'RCLError', 'Trigger',
    'Float64MultiArray'})


def text(path):
    return path.read_text(encoding='utf-8')


def outside_code(lines):
    """Yield (index, line) of the lines outside fenced code blocks."""
    fenced = False
    for index, line in enumerate(lines):
        if line.lstrip().startswith('```'):
            fenced = not fenced
            continue
        if not fenced:
            yield index, line


def tables(markdown):
    """Return each table as a list of (line number, line), as GitHub splits them."""
    lines = markdown.split('\n')
    found, current, previous = [], [], None
    for index, line in outside_code(lines):
        if line.startswith('|') and previous == index - 1 and current:
            current.append((index + 1, line))
        elif line.startswith('|'):
            current = [(index + 1, line)]
            found.append(current)
        previous = index if line.startswith('|') else None
    return found


def cells(line):
    """Return the cells of one table row (escaped pipes stay inside a cell)."""
    parts = CELL_SPLIT.split(line.strip())
    return [part.strip() for part in parts[1:-1]]


def code_blocks(markdown):
    """Return the fenced code blocks' contents, in order, each a list of lines."""
    blocks, current = [], None
    for line in markdown.split('\n'):
        if line.lstrip().startswith('```'):
            if current is None:
                current = []
            else:
                blocks.append(current)
                current = None
        elif current is not None:
            current.append(line)
    return blocks


def headings(markdown):
    """Return (level, title) of each heading outside code."""
    out = []
    for _, line in outside_code(markdown.split('\n')):
        match = re.match(r'^(#{1,6}) (.+?)\s*$', line)
        if match:
            out.append((len(match.group(1)), match.group(2)))
    return out


def anchor(title):
    """Return a heading's GitHub anchor: lowercase, no code marks or punctuation, '-' for ' '."""
    slug = title.strip().lower().replace('`', '')
    slug = re.sub(r'[^\w\- ]', '', slug)
    return slug.replace(' ', '-')


def anchors(markdown):
    """Return every anchor of a document (GitHub numbers repeats: x, x-1, ...)."""
    seen = {}
    out = set()
    for _, title in headings(markdown):
        slug = anchor(title)
        count = seen.get(slug, 0)
        out.add(slug if count == 0 else f'{slug}-{count}')
        seen[slug] = count + 1
    return out


def section(markdown, title):
    """Return the text under the heading ``title``, up to the next one of its level or above."""
    lines = markdown.split('\n')
    for index, line in enumerate(lines):
        match = re.match(r'^(#+) (.+?)\s*$', line)
        if match and match.group(2) == title:
            level = len(match.group(1))
            body = []
            for rest in lines[index + 1:]:
                deeper = re.match(r'^(#+) ', rest)
                if deeper and len(deeper.group(1)) <= level:
                    break
                body.append(rest)
            return '\n'.join(body)
    raise AssertionError(f'no section {title!r}')


def constant(relative, name):
    """Return a module-level constant's value from the source (no import), or its Call node."""
    tree = ast.parse(text(REPO / relative))
    for node in tree.body:
        targets = (node.targets if isinstance(node, ast.Assign)
                   else [node.target] if isinstance(node, ast.AnnAssign) else [])
        if any(isinstance(t, ast.Name) and t.id == name for t in targets) and node.value:
            if isinstance(node.value, ast.Call):
                return node.value
            return ast.literal_eval(node.value)
    raise AssertionError(f'{relative} defines no constant {name}')


def keyword(call, name):
    """Return the literal keyword argument ``name`` of a Call node."""
    for item in call.keywords:
        if item.arg == name:
            return ast.literal_eval(item.value)
    raise AssertionError(f'the call has no keyword {name}')


def quoted(pattern, markdown=None):
    """Return every match of ``pattern`` in the README (at least one), as its groups."""
    found = re.findall(pattern, markdown if markdown is not None else text(README))
    assert found, f'the README no longer says {pattern!r}: update this test with it'
    return found


# ---------------------------------------------------------------------------------------------
# Structure
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize('path', DOCS, ids=lambda p: p.name)
def test_every_table_has_a_header_and_rows_of_its_width(path):
    found = tables(text(path))
    assert found, f'{path.name} has no table'
    for table in found:
        first_line, header = table[0]
        assert len(table) >= 2 and SEPARATOR.match(table[1][1]), (
            f'{path.name}:{first_line}: a table without a separator row under its header (a '
            'blank line inside a table makes its rest a table without a header)')
        width = len(cells(header))
        assert len(cells(table[1][1])) == width, f'{path.name}:{table[1][0]}: separator width'
        for number, row in table[2:]:
            assert len(cells(row)) == width, (
                f'{path.name}:{number}: {len(cells(row))} cells, the header has {width}')


def test_no_table_is_broken_by_a_blank_line():
    lines = text(README).split('\n')
    kept = dict(outside_code(lines))
    for index in range(1, len(lines) - 1):
        if (index in kept and not lines[index].strip() and (index - 1) in kept
                and lines[index - 1].startswith('|') and lines[index + 1].startswith('|')):
            assert SEPARATOR.match(lines[index + 2]) if index + 2 < len(lines) else False, (
                f'README.md:{index + 1}: a blank line inside a table; the rows after it render '
                'without a header')


def test_the_two_commands_come_first():
    markdown = text(README)
    first = code_blocks(markdown)[0]
    commands = [line.split('#')[0].strip() for line in first if line.strip()]
    assert commands == ['make demo', 'make test'], first
    before = markdown.split('```')[0]
    assert [level for level, _ in headings(before)] == [1], (
        'only the title may come before the two commands')


def test_the_contents_list_every_section_and_each_anchor_exists():
    markdown = text(README)
    contents = section(markdown, 'Contents')
    targets = [target[1:] for target in LINK.findall(contents) if target.startswith('#')]
    wanted = [anchor(title) for level, title in headings(markdown)
              if level in (2, 3) and title != 'Contents']
    assert targets, 'the Contents section links nothing'
    missing = [slug for slug in wanted if slug not in targets]
    assert not missing, f'sections missing from the Contents: {missing}'
    order = [slug for slug in targets if slug in wanted]
    assert order == [slug for slug in wanted if slug in targets], 'Contents out of order'


@pytest.mark.parametrize('path', DOCS, ids=lambda p: p.name)
def test_links_land(path):
    markdown = text(path)
    own = anchors(markdown)
    for target in LINK.findall(markdown):
        if re.match(r'^[a-z]+://', target):
            continue
        file_part, _, fragment = target.partition('#')
        destination = (path.parent / file_part).resolve() if file_part else path
        assert destination.exists(), f'{path.name}: link to {target}: no such file'
        if fragment:
            known = own if not file_part else anchors(text(destination))
            assert fragment in known, f'{path.name}: link to {target}: no such heading'


def test_cited_sections_of_the_derivation_exist():
    """``doc/derivation.md §IK`` in the README and the code names a heading that exists."""
    titles = {title for _, title in headings(text(REPO / 'doc' / 'derivation.md'))}
    sources = [README, *sorted(PACKAGE.rglob('*.py')), *sorted((REPO / 'config').glob('*.yaml'))]
    cited = [after for source in sources
             for after in re.findall(r'derivation\.md §([^\n]{0,40})', text(source))]
    assert cited, 'nothing cites a section of doc/derivation.md'
    unknown = [after for after in cited if not any(after.startswith(t) for t in titles)]
    assert not unknown, f'cited sections that do not exist: {unknown}'


# ---------------------------------------------------------------------------------------------
# Claims against the code
# ---------------------------------------------------------------------------------------------

def expand(path):
    """``a/{b,c}.py`` -> a/b.py, a/c.py."""
    match = re.search(r'\{([^}]*)\}', path)
    if not match:
        return [path]
    head, tail = path[:match.start()], path[match.end():]
    return list(itertools.chain.from_iterable(
        expand(head + choice + tail) for choice in match.group(1).split(',')))


@pytest.mark.parametrize('path', DOCS, ids=lambda p: p.name)
def test_quoted_paths_exist(path):
    quoted_paths = [span for span in CODE_SPAN.findall(text(path))
                    if span.split('/')[0] in REPO_DIRS and '/' in span
                    and re.fullmatch(r'[\w./{},-]+', span)]
    assert quoted_paths
    missing = [p for span in quoted_paths for p in expand(span) if not (REPO / p).exists()]
    assert not missing, f'{path.name} names paths that do not exist: {missing}'


@functools.lru_cache(maxsize=None)
def our_classes():
    """Class name -> its methods, of every class in the package; plus the interfaces' names."""
    classes = {}
    for source in PACKAGE.rglob('*.py'):
        for node in ast.walk(ast.parse(text(source))):
            if isinstance(node, ast.ClassDef):
                classes.setdefault(node.name, set()).update(
                    item.name for item in node.body
                    if isinstance(item, (ast.FunctionDef, ast.AsyncFunctionDef)))
    for interface in itertools.chain(*(INTERFACES.glob(f'{kind}/*.{kind}')
                                       for kind in ('msg', 'srv', 'action'))):
        classes.setdefault(interface.stem, set())
    return classes


@pytest.mark.parametrize('path', DOCS[:2], ids=lambda p: p.name)
def test_quoted_class_names_exist(path):
    """`RosClient` once stood for RosSession: every quoted CamelCase name is a real class."""
    classes = our_classes()
    for span in CODE_SPAN.findall(text(path)):
        match = re.fullmatch(r'([A-Z][a-z0-9]+[A-Z]\w*)(?:\.(\w+))?', span)
        if not match or match.group(1) in EXTERNAL_NAMES:
            continue
        name, member = match.groups()
        assert name in classes, f'{path.name} quotes `{span}`: no such class in the package'
        if member and not member[0].isupper():
            assert member in classes[name], f'{path.name}: {name} has no method {member}'


def test_graph_table_lists_the_nodes_of_the_bring_up():
    graph = next(table for table in tables(text(README))
                 if cells(table[0][1])[:3] == ['node', 'kind', 'name'])
    listed = {cells(row)[0] for _, row in graph[2:]}
    assert listed == {spec.name for spec in bringup.NODES}


def test_every_interface_and_ros_name_is_in_the_tables():
    """Each .msg/.srv/.action has its row; each topic, service, action of core/names.py its own."""
    markdown = text(README)
    interface_table = next(table for table in tables(markdown)
                           if cells(table[0][1])[:2] == ['interface', 'kind'])
    listed = {cells(row)[0].strip('`') for _, row in interface_table[2:]}
    files = {path.stem for kind in ('msg', 'srv', 'action')
             for path in INTERFACES.glob(f'{kind}/*.{kind}')}
    assert files and listed == files, (sorted(files - listed), sorted(listed - files))
    graph = next(table for table in tables(markdown)
                 if cells(table[0][1])[:3] == ['node', 'kind', 'name'])
    in_graph = {cells(row)[2].strip('`') for _, row in graph[2:]}
    tree = ast.parse(text(PACKAGE / 'core' / 'names.py'))
    names = {node.targets[0].id: node.value.value for node in tree.body
             if isinstance(node, ast.Assign) and isinstance(node.value, ast.Constant)
             and node.targets[0].id.endswith(('_TOPIC', '_SERVICE', '_ACTION'))}
    assert names, 'core/names.py names no topic'
    missing = {name: value for name, value in names.items() if value not in in_graph}
    assert not missing, f'in core/names.py, not in the graph table: {missing}'


def test_base_parameter_count_is_what_the_code_finds():
    """The arm's base parameters, and the fits' with a torque bias per joint, as quoted."""
    from arm_kinematics.identification import rigid_body
    model = rigid_body.arm_model()
    count = rigid_body.base_parameters(rigid_body.Regressor(model)).count
    biased = rigid_body.base_parameters(rigid_body.Regressor(model, bias=True)).count
    quotes = {int(n) for n in quoted(r'(\d+)\s+base\s+parameters')}
    assert count in quotes and quotes <= {count, biased}, (
        f'the README says {sorted(quotes)}; the arm has {count}, {biased} with the biases')
    docstring = ast.get_docstring(ast.parse(text(PACKAGE / 'identification' / 'rigid_body.py')))
    assert [int(n) for n in re.findall(r'(\d+) base parameters', docstring)] == [count]


def test_figures_quoted_from_constants():
    """Numbers the README states match the constants they come from."""
    assert quoted(r'effort\s+command within (\S+) s') == [
        f"{constant('arm_kinematics/identification/runner.py', 'STEP_RESPONSE_TIMEOUT_S'):g}"]
    order, window = quoted(r'differentiator \(order (\d+), (\S+) s window\)')[0]
    filters = 'arm_kinematics/identification/filters.py'
    assert (int(order), float(window)) == (constant(filters, 'SG_ORDER'),
                                           constant(filters, 'SG_WINDOW'))
    assert quoted(r'up to (\d+) dropped\s+samples') == [
        str(constant(filters, 'MAX_FILLED_SAMPLES'))]
    assert quoted(r'more than (\d+) names') == [
        str(constant('arm_kinematics/core/joint_state.py', 'MAX_JOINT_NAMES'))]
    assert set(quoted(r'at most (\d+) samples')) == {
        str(constant('arm_kinematics/nodes/sysid_node.py', 'TORQUE_POINTS'))}
    wn = constant('arm_kinematics/dynamics/simulation.py', 'NATURAL_FREQUENCY_RAD_S')
    assert quoted(r'Kp = (\d+) s⁻²,\s+Kd = (\d+) s⁻¹') == [(f'{wn * wn:g}', f'{2 * wn:g}')]
    qos = constant('arm_kinematics/ros/common.py', 'SERVICE_CLIENT_QOS')
    assert quoted(r'`RosSession` uses depth (\d+)') == [str(keyword(qos, 'depth'))]
    assert set(quoted(r'http://127\.0\.0\.1:(\d+)/')) == {
        str(constant('arm_kinematics/cli/view.py', 'DEFAULT_PORT'))}


def test_make_targets_exist_and_test_fast_takes_what_the_makefile_says():
    makefile = text(REPO / 'Makefile')
    targets = set(re.findall(r'^([\w-]+):', makefile, flags=re.MULTILINE))
    named = set(re.findall(r'`make ([\w-]+)', text(README)))
    assert named and named <= targets, f'make targets the README names: {named - targets}'
    claim = quoted(r'`make test-fast` \| [^|]*: about ([^|]+?) \|')[0]
    assert claim in makefile, f'the README says test-fast takes about {claim}; the Makefile not'


def test_the_derivations_figures_are_the_codes():
    """doc/derivation.md's figures, handwritten and the package's, are the code's."""
    table = constant('arm_kinematics/identification/experiments.py', 'DERIVATION_TABLE')
    derivation = text(REPO / 'doc' / 'derivation.md')
    rows = {cells(row)[0].split(',')[0]: cells(row)
            for _, row in tables(section(derivation, 'The figures'))[0][2:]}
    for parameter, symbol in (('gravity_cos', 'G'), ('damping', 'B'), ('inertia', 'I')):
        value = table['shoulder'][parameter]
        _, handwritten, ours = rows[symbol]
        ours = ours.replace('\u2212', '-')    # the page's minus sign
        assert handwritten == f'{abs(value):g}', (symbol, handwritten, value)
        assert ours.startswith((f'{value:g} ', f'gc = {value:g} ')), (symbol, ours, value)
    initial = constant('arm_kinematics/identification/per_joint.py', 'INITIAL_WINDOW')
    assert f'over the first {initial:g} s' in derivation


def test_every_file_citing_the_derivation_names_doc_derivation_md():
    """'the derivation' was once cited 67 times and was nowhere: each file citing it says where."""
    roots = ('arm_kinematics', 'test', 'bench', 'tools', 'launch', 'config')
    sources = [README, *(path for root in roots for path in sorted((REPO / root).rglob('*'))
                         if path.suffix in ('.py', '.yaml', '.sh', '.md'))]
    citing = [path for path in sources
              if re.search(r'\bthe derivation\b', text(path), flags=re.IGNORECASE)]
    assert citing, 'nothing cites the derivation: drop this test'
    silent = [str(path.relative_to(REPO)) for path in citing
              if 'doc/derivation.md' not in text(path)]
    assert not silent, f'these cite "the derivation" without naming doc/derivation.md: {silent}'
