"""Device drivers for hapex: byte-level protocols, transports and faithful mocks.

This package is standalone: it never imports ``hapex``.
"""
