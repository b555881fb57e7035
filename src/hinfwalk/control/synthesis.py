"""The one synthesis cache: the Riccati designs of one gait, computed on first use and kept by configuration.

Every path that builds a controller (:func:`hinfwalk.controller`, the
registry, a scenario run, ``reproduce``, the atlas workers, the export) takes
its designs from a :class:`Syntheses`, keyed by the configuration's
:meth:`~hinfwalk.control.config.ControllerConfig.synthesis_key`: two
configurations that differ only in what the synthesis does not read (the torque
shaping, the observer's reference, the HZD gains) share one design.
"""

from __future__ import annotations

from .config import ControllerConfig
from .design_store import load_or_design

__all__ = ["Syntheses"]


class Syntheses:
    """The designs of one gait, by synthesis key.

    Parameters
    ----------
    gait : Gait
        The orbit every design linearizes about (its ``model`` is the robot).

    Examples
    --------
    >>> designs = Syntheses(gait)                                   # doctest: +SKIP
    >>> designs.output_feedback(OutputFeedbackConfig.robust(gait))  # doctest: +SKIP
    """

    def __init__(self, gait):
        self.gait = gait
        self._designs: dict = {}

    def __len__(self) -> int:
        return len(self._designs)

    def keys(self) -> list:
        """The synthesis keys computed so far.

        Returns
        -------
        list of tuple
        """
        return list(self._designs)

    def state_feedback(self, config: ControllerConfig):
        """The transverse state feedback (16), (23) of Theorem 3 for ``config`` (its gamma, eps, rho, jump, terminal,
        channels).

        Parameters
        ----------
        config : StateFeedbackConfig or OutputFeedbackConfig

        Returns
        -------
        StateFeedbackDesign
        """
        from .state_feedback import design_state_feedback

        key = config.state_feedback_key()
        if key not in self._designs:
            g = self.gait
            self._designs[key] = load_or_design(
                "state_feedback",
                g,
                key,
                lambda: design_state_feedback(
                    g.model,
                    g,
                    rho=config.rho,
                    eps=config.eps,
                    gamma=config.gamma,
                    jump=config.jump,
                    terminal=config.terminal,
                    channels=config.channel_spec,
                ),
            )
        return self._designs[key]

    def output_feedback(self, config: ControllerConfig):
        """The output-feedback synthesis (16), (17) with the jumps (23), (24) for ``config``.

        Parameters
        ----------
        config : OutputFeedbackConfig

        Returns
        -------
        OutputFeedbackDesign
        """
        from .output_feedback import design_output_feedback

        key = config.synthesis_key()
        if key not in self._designs:
            g = self.gait
            sf = self.state_feedback(config)
            self._designs[key] = load_or_design("output_feedback", g, key, lambda: design_output_feedback(
                g.model, g, rho=config.rho, rho3=config.rho3, eps=config.eps, gamma=config.gamma,
                sigma_y=config.sigma_y, sigma_c=config.sigma_c, state_feedback=sf, jump=config.jump,
                terminal=config.terminal, disturbance=config.disturbance, channels=config.channel_spec,
            ))  # fmt: skip
        return self._designs[key]

    def design(self, config: ControllerConfig):
        """The design ``config`` needs (state or output feedback), or None if it needs none.

        Parameters
        ----------
        config : ControllerConfig

        Returns
        -------
        StateFeedbackDesign, OutputFeedbackDesign or None
        """
        key = config.synthesis_key()
        if key is None:
            return None
        return self.state_feedback(config) if key[0] == "state_feedback" else self.output_feedback(config)
