"""Running a config: the pipeline (stage, make frames, merge, swap), the
work of one scene variation, the per-frame writer and the backends that make
frames in this process, helper processes or Ray."""
