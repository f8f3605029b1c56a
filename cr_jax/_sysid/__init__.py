"""System identification of motor-driven robots from mocap recordings of their tip (one
quasi-static sequence in time order): `_parameters` (what is fitted and how the unknowns map onto
the robot, the model's fixed parts) -> `_predict` (the rows' statics and their exact Jacobian) ->
`_result` (the fit's report, predictions of held-out rows) -> `_fit` (`fit_recording`)."""

from ._fit import fit_recording as fit_recording
from ._parameters import DEFAULT_RECORDING_PARAMETERS as DEFAULT_RECORDING_PARAMETERS
from ._parameters import RECORDING_PARAMETERS as RECORDING_PARAMETERS
from ._parameters import RecordingModel as RecordingModel
from ._parameters import recording_blocks as recording_blocks
from ._parameters import recording_values as recording_values
from ._predict import friction_states as friction_states
from ._predict import recording_jacobian as recording_jacobian
from ._predict import recording_markers as recording_markers
from ._predict import rmse_mm as rmse_mm
from ._result import RecordingFit as RecordingFit
from ._result import pattern_errors as pattern_errors
from ._result import prediction_summary as prediction_summary
