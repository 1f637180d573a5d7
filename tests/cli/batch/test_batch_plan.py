"""Planning a batch (smoothcli.cli.batch.plan): the glob translator against fnmatch, folder walks, the
cp-like rules for SOURCE... DEST, and every refusal, on real paths in a temporary folder."""
import fnmatch
import os
import re

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from smoothcli.cli.batch.plan import Identities, glob_regex, inside, matches, pending, plan, supported_files, walk
from smoothcli.cli.batch.tasks import SKIPPED, STDIO, BatchOptions, Task, UsageProblem


def touch(path, text=""):
    os.makedirs(os.path.dirname(str(path)), exist_ok=True)
    with open(path, "w") as f:
        f.write(text)
    return str(path)


@pytest.fixture()
def scans(tmp_path):
    """scans/{a.ply, B.OBJ, notes.md, .hidden.ply, .git/x.ply, sub/c.off, sub/deep/d.ply, sub/p.xyz,
    sub/metrics.csv}"""
    root = tmp_path / "scans"
    for rel in ("a.ply", "B.OBJ", "notes.md", ".hidden.ply", ".git/x.ply", "sub/c.off", "sub/deep/d.ply",
                "sub/p.xyz", "sub/metrics.csv"):
        touch(root / rel)
    return root


# ------------------------------------------------------------------------------------- --glob
# Patterns without '/' match a file name as fnmatch does (a name has no '/', so '*' cannot cross one).
# The alphabet leaves out what the shell and fnmatch read differently ('^' negates a set in bash and in
# smoothcli, and is literal in fnmatch) and ranges ('-').
NAME = st.text(alphabet="ab.[]!&|~", max_size=6)
PATTERN = st.text(alphabet="ab.*?[]!&|~", max_size=7)


@settings(max_examples=400, deadline=None)
@given(PATTERN, NAME)
def test_glob_on_names_agrees_with_fnmatch(pattern, name):
    assert bool(glob_regex(pattern).match(name)) == fnmatch.fnmatchcase(name, pattern)


@pytest.mark.parametrize("pattern, path, taken", [
    ("*.ply", "a.ply", True),
    ("*.ply", "sub/a.ply", False),  # '*' stops at '/'
    ("?.ply", "sub/a.ply", False),
    ("sub/*", "sub/c.off", True),
    ("sub/*", "sub/deep/d.ply", False),
    ("sub/**", "sub/deep/d.ply", True),
    ("**/*.ply", "d.ply", True),  # '**/' matches no folder at all
    ("**/*.ply", "a/b/c/d.ply", True),
    ("**/deep/*.ply", "sub/deep/d.ply", True),
    ("**/deep/*.ply", "sub/deeper/d.ply", False),
    ("scan_[0-9][0-9].obj", "scan_07.obj", True),
    ("scan_[0-9][0-9].obj", "scan_7a.obj", False),
    ("[!a]*.ply", "a1.ply", False),
    ("[^a]*.ply", "b1.ply", True),  # '^' negates, as in bash
    ("[]x].ply", "].ply", True),  # a leading ']' is a member
    ("[ab.ply", "[ab.ply", True),  # an unclosed '[' is a literal
    ("a+(1).ply", "a+(1).ply", True),  # regex specials are literals
    ("a+(1).ply", "aa(1).ply", False),
    ("[\\]x.ply", "\\x.ply", True),  # a backslash in a set is a member
    ("[[]x", "[x", True),  # so are '[' and the set operators re reserves
    ("[&&|]x", "|x", True),
])
def test_glob_on_paths(pattern, path, taken):
    assert bool(glob_regex(pattern).match(path)) is taken


def test_matches_by_extension_without_glob_and_by_name_at_any_depth():
    assert matches("sub/a.PLY", (), {"ply"}) and not matches("notes.md", (), {"ply"})
    assert matches("x/y/a.ply", ("a.*",), ())  # no '/': the name, at any depth
    assert not matches("x/y/a.ply", ("x/a.*",), ())  # with '/': the whole relative path
    assert matches("notes.md", ("*.md", "*.ply"), ())  # any of several patterns


# -------------------------------------------------------------------------------------- walks
def test_walk_takes_shape_files_sorted_and_skips_hidden_ones(scans):
    # .txt / .csv are point lists only when named or matched by --glob: folders hold tables by those names
    assert walk(str(scans)) == ["B.OBJ", "a.ply", "sub/c.off", "sub/deep/d.ply", "sub/p.xyz"]
    assert walk(str(scans), ("*.ply",)) == ["a.ply", "sub/deep/d.ply"]
    assert walk(str(scans), ("*.md", "*.csv")) == ["notes.md", "sub/metrics.csv"]  # --glob takes any name
    assert supported_files(str(scans)) == [os.path.join(str(scans), *r.split("/")) for r in walk(str(scans))]


def test_inside_follows_links_and_dots(tmp_path):
    (tmp_path / "data" / "scans").mkdir(parents=True)
    os.symlink(tmp_path / "data", tmp_path / "link")
    assert inside(str(tmp_path / "link" / "scans" / "out"), str(tmp_path / "data"))
    assert inside(str(tmp_path / "data"), str(tmp_path / "link"))
    assert not inside(str(tmp_path / "data" / "scans" / ".." / ".." / "other"), str(tmp_path / "data"))
    assert not inside(str(tmp_path / "data2"), str(tmp_path / "data"))  # a prefix is not a parent


def test_identities_see_hard_links_symlinks_and_dots(tmp_path):
    src = touch(tmp_path / "in" / "a.ply")
    os.link(src, tmp_path / "hard.ply")
    os.symlink(src, tmp_path / "soft.ply")
    ids = Identities([src])
    for other in (tmp_path / "hard.ply", tmp_path / "soft.ply", tmp_path / "in" / ".." / "in" / "a.ply"):
        assert ids.find(str(other)) == src
    assert ids.find(str(tmp_path / "in" / "b.ply")) is None
    assert ids.find(str(tmp_path / "not-yet-written.ply")) is None


# ---------------------------------------------------------------------------------- cp's rules
def outputs(p, root):
    return [os.path.relpath(t.output, root).replace(os.sep, "/") for t in p.tasks]


def test_one_file_to_a_file_a_directory_or_a_new_directory(scans, tmp_path):
    a = str(scans / "a.ply")
    p = plan([a], str(tmp_path / "x.obj"), BatchOptions())
    assert p.single and outputs(p, tmp_path) == ["x.obj"] and p.missing == []
    (tmp_path / "exists").mkdir()
    p = plan([a], str(tmp_path / "exists"), BatchOptions())
    assert not p.single and outputs(p, tmp_path) == ["exists/a.ply"]
    p = plan([a], str(tmp_path / "new") + "/", BatchOptions())
    assert not p.single and outputs(p, tmp_path) == ["new/a.ply"]


def test_several_sources_and_folders_are_mirrored_in_source_order(scans, tmp_path):
    p = plan([str(scans / "sub" / "c.off"), str(scans), str(tmp_path / "gone.ply")], str(tmp_path / "o") + "/",
             BatchOptions())
    assert outputs(p, tmp_path) == ["o/c.off", "o/B.OBJ", "o/a.ply", "o/sub/c.off", "o/sub/deep/d.ply", "o/sub/p.xyz"]
    assert [t.index for t in p.tasks] == [0, 1, 2, 3, 4, 5]
    assert p.missing == [str(tmp_path / "gone.ply")] and not p.single
    p = plan([str(scans)], str(tmp_path / "o"), BatchOptions(glob=("sub/*", "a.*")))  # not sub/deep/
    assert outputs(p, tmp_path) == ["o/a.ply", "o/sub/c.off", "o/sub/metrics.csv", "o/sub/p.xyz"]


def test_standard_input_and_output(scans, tmp_path):
    p = plan([STDIO], STDIO, BatchOptions(format="ply"))
    assert p.single and [(t.source, t.output, t.in_format, t.out_format) for t in p.tasks] == [
        (STDIO, STDIO, "ply", "ply")]
    p = plan([str(scans / "B.OBJ")], STDIO, BatchOptions())  # stdout takes the source's format...
    assert p.tasks[0].out_format == "obj"
    p = plan([str(scans / "B.OBJ")], STDIO, BatchOptions(format="off"))  # ... unless -f names one
    assert p.tasks[0].out_format == "off"
    p = plan([STDIO], str(tmp_path / "o.ply"), BatchOptions(format="obj"))
    assert (p.tasks[0].in_format, p.tasks[0].output) == ("obj", str(tmp_path / "o.ply"))


@pytest.mark.parametrize("sources, dest, opts, message", [
    ([], "o", {}, "no SOURCE given"),
    (["-", "-"], "o.ply", {"format": "ply"}, "can be given once"),
    (["-"], "o.ply", {}, "needs -f/--format"),
    (["-"], "{tmp}", {"format": "ply"}, "is a directory: with SOURCE '-'"),
    (["{scans}/a.ply", "{scans}/B.OBJ"], "-", {}, "exactly one SOURCE"),
    (["{scans}"], "-", {}, "exactly one SOURCE"),
    (["-", "{scans}/a.ply"], "{tmp}/o", {"format": "ply"}, "cannot be combined"),
    (["{scans}/a.ply", "{scans}/B.OBJ"], "{scans}/a.ply", {}, "is not a directory"),
    (["{scans}/a.ply"], "{scans}/a.ply", {}, "same file as source"),
    (["{scans}/a.ply"], "{scans}/sub/../a.ply", {}, "same file as source"),
    (["{scans}/a.ply", "{scans}/B.OBJ"], "{scans}", {}, "same file as source"),
    (["{scans}"], "{scans}/out", {}, "inside the source directory"),
    (["{scans}"], "{scans}", {}, "inside the source directory"),
    (["{scans}/a.ply", "{scans}/sub/../a.ply"], "{tmp}/o/", {}, "written by both"),
    (["{scans}/a.ply", "{scans}/B.OBJ"], "{tmp}/one.obj", {}, "several sources need an existing directory"),
    (["{scans}/a.ply"], "{tmp}/out.vrml", {}, "unknown format"),
    (["{scans}/notes.md"], "-", {}, "unknown format; name the output's with -f"),
])
def test_refusals(scans, tmp_path, sources, dest, opts, message):
    fill = {"scans": str(scans), "tmp": str(tmp_path)}
    before = sorted(os.listdir(tmp_path))
    with pytest.raises(UsageProblem, match=re.escape(message)):
        plan([s.format(**fill) for s in sources], dest.format(**fill), BatchOptions(**opts))
    assert sorted(os.listdir(tmp_path)) == before  # planning writes nothing


def test_a_hard_link_to_a_source_is_the_source(scans, tmp_path):
    os.link(scans / "a.ply", tmp_path / "other-name.ply")
    with pytest.raises(UsageProblem, match="same file as source"):
        plan([str(scans / "a.ply")], str(tmp_path / "other-name.ply"), BatchOptions())


def test_pending_skips_existing_outputs_only_when_asked(tmp_path):
    done = touch(tmp_path / "done.ply", "finished earlier")
    tasks = [Task(0, "a.ply", done), Task(1, "b.ply", str(tmp_path / "new.ply")), Task(2, "c.ply", STDIO)]
    todo, skipped = pending(tasks, BatchOptions(skip_existing=True))
    assert [t.index for t in todo] == [1, 2] and [(r.index, r.status) for r in skipped] == [(0, SKIPPED)]
    todo, skipped = pending(tasks, BatchOptions())
    assert [t.index for t in todo] == [0, 1, 2] and skipped == []


def test_pop_from_takes_only_the_batch_options():
    kw = {"format": "ply", "glob": ("*.ply",), "jobs": 2, "skip_existing": True, "fail_fast": False,
          "quiet": True, "debug": False, "report": None, "sigma": 0.3}
    opts = BatchOptions.pop_from(kw, command="noise")
    assert kw == {"sigma": 0.3}
    assert (opts.format, opts.glob, opts.jobs, opts.skip_existing, opts.quiet, opts.command, opts.executor) == (
        "ply", ("*.ply",), 2, True, True, "noise", "local")
    assert opts.prog == "smoothcli noise" and BatchOptions().prog == "smoothcli"
