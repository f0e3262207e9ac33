"""Commands of the ``ros2`` tool (one module or package each)."""
