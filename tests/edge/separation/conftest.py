"""MuJoCo picks its GL backend when first imported: set the twin's headless default first
(``edge.twin`` itself imports no simulator), since some tests here compare with MuJoCo and
one renders a short twin recording."""

import edge.twin  # noqa: F401
