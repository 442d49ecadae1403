"""generator.table_writer: the library versions recorded in a table file."""

import h5py
import mpmath
import numpy
import scipy
import sympy

from generator.table_writer import library_versions


def test_library_versions_are_the_imported_ones():
    v = library_versions()
    assert v["numpy"] == numpy.__version__ and v["scipy"] == scipy.__version__
    assert v["sympy"] == sympy.__version__ and v["mpmath"] == mpmath.__version__ and v["h5py"] == h5py.__version__
