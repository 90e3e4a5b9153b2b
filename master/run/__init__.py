"""One run (``mbej-cosim run``): its plan (size, time, memory, known before it runs) and its job."""
