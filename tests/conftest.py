import torch as th

# The test networks are small: more threads only add synchronisation (and contend on 2 cores)
th.set_num_threads(1)
