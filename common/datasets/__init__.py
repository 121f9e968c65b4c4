"""Dataset readers and writers (Boreas, MulRan, Oxford) behind one interface."""
