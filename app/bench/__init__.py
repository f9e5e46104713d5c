"""The engine's speed beside its references (``ctrnn-lab bench``), apart from the model.

``app.bench.bench`` measures a workload on 1 and all threads, against the same code interpreted
(``NUMBA_DISABLE_JIT=1``, in subprocesses) and against ``app.bench.reference``, an independent
pymunk + numpy implementation of a trial that the geometry tests also check the kernels with.
pymunk comes with the ``bench`` extra (``pip install 'ctrnn-lab[bench]'``; ``test`` includes it).
"""
