"""src/ says why, not when: no issue numbers and no commit hashes in its comments and
docstrings (history belongs in CHANGELOG.md, figures in docs/)."""

import io
import pathlib
import re
import tokenize

SRC = pathlib.Path(__file__).resolve().parent.parent / 'src'
ISSUE = re.compile(r'\bissues? #?\d+\b|\(#\d+\)', re.IGNORECASE)
# a hexadecimal word of 7 to 40 digits with letters and digits both: a commit hash
HASH = re.compile(r'\b(?=[0-9a-f]*[a-f])(?=[0-9a-f]*[0-9])[0-9a-f]{7,40}\b')


def prose(path: pathlib.Path):
    """(line, text) of every comment and docstring-like string of a module."""
    tokens = tokenize.generate_tokens(io.StringIO(path.read_text(encoding='utf-8')).readline)
    previous = None
    for token in tokens:
        if token.type == tokenize.COMMENT:
            yield token.start[0], token.string
        elif token.type == tokenize.STRING and token.string.lstrip('rbuRBU').startswith(
                ('"""', "'''")) and previous in (None, tokenize.INDENT, tokenize.NEWLINE,
                                                   tokenize.DEDENT, tokenize.NL):
            yield token.start[0], token.string
        if token.type not in (tokenize.COMMENT, tokenize.NL):
            previous = token.type


def offending(pattern: re.Pattern) -> list[str]:
    found = []
    for path in sorted(SRC.rglob('*.py')):
        if 'build' in path.parts:
            continue
        for line, text in prose(path):
            for match in pattern.finditer(text):
                found.append(f'{path.relative_to(SRC)}:{line}: {match.group(0)}')
    return found


def test_no_issue_number_in_src_comments_or_docstrings():
    assert not offending(ISSUE), offending(ISSUE)


def test_no_commit_hash_in_src_comments_or_docstrings():
    assert not offending(HASH), offending(HASH)


def test_the_patterns_find_what_they_look_for():
    assert ISSUE.search('as issue 15 asked') and ISSUE.search('fixed (#12)')
    assert HASH.search('since 5bf3bd8 it') and not HASH.search('a 1280x720 frame, 0.25 s')
    assert not HASH.search('deadbeef'[:6]) and not HASH.search('1234567')
