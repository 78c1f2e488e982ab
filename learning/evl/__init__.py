"""The reward model: the goal posterior (SMBI), the guidance features H1-H4 and the
evolving reward they shape (Eq. 1-10), with :class:`~learning.evl.model.EvlModel` the
per-episode update of Algorithm 1."""
