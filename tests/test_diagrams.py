"""diagrams/ holds the current diagram of the default scenario."""
from pmaf_drake.diagrams import default_diagram_graphviz, dot_path, normalize_graphviz


def test_normalize_renumbers_ids_in_order():
    assert normalize_graphviz("s140 -> s7; s140 -> s9") == "s0 -> s1; s0 -> s2"


def test_normalize_sorts_edges():
    a = "digraph _12 {\ns5 [x];\ns6 [y];\ns5 -> s6;\ns6 -> s5;\n}\n"
    b = "digraph _99 {\ns7 [x];\ns9 [y];\ns9 -> s7;\ns7 -> s9;\n}\n"
    assert normalize_graphviz(a) == normalize_graphviz(b)


def test_committed_diagram_is_up_to_date():
    assert dot_path().exists(), "run: python -m pmaf_drake.diagrams"
    assert dot_path().read_text() == default_diagram_graphviz(), (
        "diagrams/ is out of date: run python -m pmaf_drake.diagrams")
