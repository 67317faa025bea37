"""The report of a reproduction: the HTML page, its figures and tables, and the pipeline that
fills it."""

from .html import *  # noqa: F403
from .html import __all__  # noqa: F401
