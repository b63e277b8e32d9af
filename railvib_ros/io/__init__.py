"""File input/output: ground-table cache, result files, MCAP recording."""
