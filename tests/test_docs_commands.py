"""The command lines the README and docs/ show are the command line's own:
each one in a code block parses (its subcommand, options and values), the
experiments and runs it names exist and so do the files it names; each one
quoted in the text names only options its subcommand has."""
import re
import shlex
from pathlib import Path

import pytest

from dynmod_drake.app import cli

ROOT = Path(__file__).resolve().parent.parent
DOCS = [ROOT / "README.md"] + sorted((ROOT / "docs").glob("*.md"))
#: where a command line ends in a shell line: the operators after it
SHELL = {";", "&", "&&", "|", "||", ">", ">>", "<", "2>"}


def _lines():
    """(where, command line, in a code block?) of every ``dynmod ...`` the documents show."""
    for path in DOCS:
        block = False
        for number, line in enumerate(path.read_text().splitlines(), 1):
            where = f"{path.relative_to(ROOT)}:{number}"
            if line.lstrip().startswith("```"):
                block = not block
            elif block:
                m = re.search(r"(?:^|\bdo |; |&& )\s*(?:\$ )?(dynmod\s.*)", line)
                if m:
                    yield where, m.group(1), True
            else:
                for m in re.finditer(r"`(dynmod [^`]*)`", line):
                    yield where, m.group(1), False


def _words(text):
    """The words of a shell line up to its first operator, ``$(...)`` as one word, comments left out."""
    lexer = shlex.shlex(re.sub(r"\$\([^)]*\)", "DIR", text), posix=True, punctuation_chars=";&|<>")
    lexer.whitespace_split = True
    words = []
    for word in lexer:
        if word in SHELL:
            break
        words.append(word)
    return words


BLOCKS = [(where, line) for where, line, block in _lines() if block]
QUOTED = [(where, line) for where, line, block in _lines() if not block]


def test_the_documents_show_command_lines():
    """The extraction finds what it checks (a regex that matched nothing would pass every test)."""
    assert len(BLOCKS) >= 20 and len(QUOTED) >= 50
    assert any(line.startswith("dynmod reproduce my.yaml::") for _, line in BLOCKS)


@pytest.mark.parametrize("where,line", BLOCKS, ids=[w for w, _ in BLOCKS])
def test_each_command_line_in_a_code_block_parses_and_names_what_exists(where, line, monkeypatch, capsys):
    monkeypatch.chdir(ROOT)
    words = _words(line)[1:]
    try:
        args = cli.make_parser().parse_args(words)
    except SystemExit:
        pytest.fail(f"{where}: {line!r} does not parse: {capsys.readouterr().err.strip()}")
    after = words[words.index(args.command) + 1:]       # (the top level's options come before the subcommand)
    unknown = [w for w in after if w.startswith("--") and w.split("=")[0] not in _options(cli.make_parser())[args.command]]
    assert not unknown, f"{where}: {line!r}: dynmod {args.command} has no {unknown[0]} (an abbreviation?)"
    placeholder = re.compile(r"^(my|your)[\w.]*\.ya?ml$")      # a user's own file, named as an example
    named = list(getattr(args, "names", None) or [])
    for name in named + [getattr(args, a) for a in ("scenario", "model") if getattr(args, a, None)]:
        file = name.rpartition(cli.RUN_OF_A_FILE)[0] or name
        if placeholder.match(file):
            continue
        if cli._is_path(file, cli._shipped_names()):
            assert (ROOT / file).is_file(), f"{where}: {line!r} names {file}, which the repository has not"
    shipped = [n for n in named if cli.RUN_OF_A_FILE not in n and not cli._is_path(n, cli._shipped_names())]
    if shipped:
        cli._resolve(shipped)           # an experiment or run the project has not: a UsageError
    if args.command == "map":
        assert args.name in cli.MAP_CHOICES, f"{where}: no map {args.name!r}"


def _options(parser):
    """{subcommand: its option strings}, and the top level's under None."""
    sub = next(a for a in parser._actions if a.dest == "command")
    return {None: set(parser._option_string_actions)} | {name: set(p._option_string_actions)
                                                         for name, p in sub.choices.items()}


@pytest.mark.parametrize("where,line", QUOTED, ids=[w for w, _ in QUOTED])
def test_each_command_quoted_in_the_text_names_its_subcommands_options(where, line):
    options = _options(cli.make_parser())
    words = [w for w in re.split(r"[\s\[\]|]+", line) if w]
    at = next((i for i, w in enumerate(words) if i and not w.startswith("-")), None)
    command = words[at] if at else None
    assert command in options and command is not None, f"{where}: {line!r}: no subcommand {command!r}"
    for i, word in enumerate(words[1:], 1):
        if word.startswith("--"):
            valid = options[command] if i > at else options[None]
            assert word.split("=")[0] in valid, f"{where}: {line!r}: dynmod {command if i > at else ''} has no {word}"


def _python_blocks(path):
    return re.findall(r"^```python\n(.*?)^```", path.read_text(), re.S | re.M)


@pytest.mark.slow           # two simulations of 6 s
def test_the_python_blocks_of_docs_run_as_written():
    """Every Python block of docs/ runs from the repository's folder (the README's own example is
    run by tests/test_own_robot.py); the sampled-data check prints what its text says: at 20 ms the
    w_hat law with T Lambda tau^2 = 0.9 holds and with 1.1 diverges (docs/sampled_data.md, 2.4)."""
    import subprocess
    import sys
    blocks = {path.name: _python_blocks(path) for path in DOCS[1:]}
    assert sum(map(len, blocks.values())) >= 1
    for name, codes in blocks.items():
        for code in codes:
            out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
            assert out.returncode == 0, f"docs/{name}: a Python block fails:\n{out.stderr[-2000:]}"
            if name == "sampled_data.md":
                assert out.stdout.split("\n")[:2] == ["0.02 0.9 False", "0.02 1.1 True"], out.stdout
