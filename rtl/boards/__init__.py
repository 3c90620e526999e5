"""Board tops: the RAP core with the UART host bridge on a development board (``rtl/boards/ulx3s.py``)."""
