"""Relative names, resolved in a namespace as rcl resolves them, and back."""

import pytest
from tli_common import topics


def test_every_default_name_is_relative_except_none():
    names = [v for k, v in vars(topics).items() if k.isupper() and isinstance(v, str)]
    assert names and all(not n.startswith('/') for n in names), names


@pytest.mark.parametrize('namespace, fqn', [
    ('/', '/tli/observations'), ('', '/tli/observations'),
    ('/robot1', '/robot1/tli/observations'), ('robot1/', '/robot1/tli/observations'),
    ('/a/b', '/a/b/tli/observations')])
def test_resolve_and_relative_are_inverse(namespace, fqn):
    assert topics.resolve(topics.OBSERVATIONS, namespace) == fqn
    assert topics.relative(fqn, namespace) == topics.OBSERVATIONS


def test_names_outside_a_namespace_have_no_relative_name():
    assert topics.relative('/robot2/tli/observations', '/robot1') is None
    assert topics.relative('/robot10/tli/observations', '/robot1') is None
    assert topics.relative('/robot1', '/robot1') is None
    assert topics.resolve('/clock', '/robot1') == '/clock'
    with pytest.raises(ValueError):
        topics.resolve('')
