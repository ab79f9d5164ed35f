"""Exceptions raised by cableid.

Every error cableid raises on purpose derives from :class:`CableidError`; each subclass also
derives from the built-in exception a caller would naturally catch (``ValueError``,
``FileNotFoundError`` ...). Messages name the offending thing and give expected vs actual, so
that the CLI can print them as a single line.
"""

from __future__ import annotations


class CableidError(Exception):
    """Base class of every error raised by cableid on bad input or failed work."""


class InputFileNotFoundError(CableidError, FileNotFoundError):
    """An input file does not exist or cannot be read."""


class OutputPathError(CableidError, OSError):
    """An output file cannot be written: the path is a directory, a parent is a regular file,
    the directory is not writable, or writing failed (disk full ...)."""


class RobotFileError(CableidError, ValueError):
    """A robot file is missing keys, has wrong vector sizes or impossible values."""


class TopicMapError(CableidError, ValueError):
    """A topic-map file is malformed."""


class LogError(CableidError, ValueError):
    """A log cannot be used: not MCAP, empty, a missing topic or field, unknown cable names."""


class NotMcapError(LogError):
    """The file is not an MCAP file."""


class MissingStreamError(LogError):
    """A required stream (topic) is missing from the log or has no valid samples."""


class CableNameError(LogError):
    """Cable names in the log do not match the robot file (or each other)."""


class RunError(CableidError, ValueError):
    """A run's arrays do not fit together (shapes, dimension, sample times not increasing), or
    an unknown stream or log encoding is asked for."""


class IdentificationError(CableidError, RuntimeError):
    """Identification could not produce estimates."""


class NotIdentifiableError(IdentificationError, ValueError):
    """The run does not determine the parameters (too little motion, rank deficiency)."""


class LengthPoseMismatchError(NotIdentifiableError):
    """The encoder lengths and the pose disagree by a scale, a sign or an axis swap: the units
    or the frame of the log are not what the topic map says (``[units]``, ``[pose]``)."""


class TooFewPosesError(NotIdentifiableError):
    """A self-calibration log has too few samples or distinct poses for its unknowns (the
    message says how many more are needed)."""


class CsvFormatError(CableidError, ValueError):
    """A CSV file of samples (``cableid log import``) has missing or unknown columns, values
    that are not numbers, or cables that are not the robot's."""


class DesignError(CableidError, ValueError):
    """A calibration run cannot be designed (``cableid plan``): invalid options, or no
    wrench-feasible pose in the workspace."""


class InfeasibleTensionError(CableidError, ValueError):
    """No tension vector within the bounds produces the requested wrench."""


class TensionInputError(CableidError, ValueError):
    """Invalid input to a tension distribution: array shapes, bounds or method."""


class SimulationError(CableidError, RuntimeError):
    """The simulation could not be run (diverged, integration failed)."""


class SimulationInputError(SimulationError, ValueError):
    """Invalid simulation set-up: duration, step, target, trajectory, sensors, robots that do
    not match."""


class PipelineError(CableidError, ValueError):
    """A pipeline file is malformed or a batch could not be run."""


class GateFailedError(PipelineError):
    """One or more runs of a batch failed a gate."""


class EstimatorInputError(CableidError, ValueError):
    """Regressor/measurement shapes do not match the estimator, or invalid hyperparameters."""


class FrictionModelError(CableidError, ValueError):
    """A friction model has invalid parameters."""


class MethodError(CableidError, ValueError):
    """An unknown estimator name, or one the run lacks the data for."""


class CdrError(LogError):
    """A CDR message does not have the expected layout."""


class ControllerError(CableidError, ValueError):
    """Unknown controller or invalid gains."""


class WorkspaceError(CableidError, ValueError):
    """Invalid workspace request (resolution, margin, grid size, plot of a 3-D robot slice)."""


__all__ = [
    "CableNameError",
    "CableidError",
    "CdrError",
    "ControllerError",
    "CsvFormatError",
    "DesignError",
    "EstimatorInputError",
    "FrictionModelError",
    "GateFailedError",
    "IdentificationError",
    "InfeasibleTensionError",
    "InputFileNotFoundError",
    "LengthPoseMismatchError",
    "LogError",
    "MethodError",
    "MissingStreamError",
    "NotIdentifiableError",
    "NotMcapError",
    "OutputPathError",
    "PipelineError",
    "RobotFileError",
    "RunError",
    "SimulationError",
    "SimulationInputError",
    "TensionInputError",
    "TooFewPosesError",
    "TopicMapError",
    "WorkspaceError",
]


class InputTooLargeError(CableidError, ValueError):
    """An input file is larger than what it can hold (a robot file of megabytes, a device that
    gives endless bytes); the message gives the size and the limit."""


__all__ += ["InputTooLargeError"]


class ChunkDamageError(LogError):
    """A chunk of a log cannot be inflated within its limits (bad compression, a declared size
    past the limits, more bytes than declared). The walker catches it: the chunk is skipped as
    damage and counted, the rest of the log is read."""


__all__ += ["ChunkDamageError"]
