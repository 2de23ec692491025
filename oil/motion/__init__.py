"""Motion classification from phone sensors (thesis chapter 6).

``sensor_log`` (SensorLog, CSV form) → ``preprocess`` (§6.4.2) → ``features`` (Table 6.1,
3 Hz frames, 7-bin discretisation) → ``labeller`` (linear-chain CRF, Eq. 6.1-6.2, batch and
streaming) → ``segmentation`` (unit motions, §6.2, §8.2.6); ``labels`` (factorised labels,
§6.1.1), ``metrics`` (§6.5.1), ``readers`` (HAPT, mall traces). See docs/motion.md.
"""
