"""Files: robot descriptions (JSON/TOML), measurement CSVs, result tables, JSON records and the
MuJoCo export (MJCF)."""

from ._json import UNITS as UNITS
from ._json import fit_json as fit_json
from ._json import solution_record as solution_record
from ._json import to_jsonable as to_jsonable
from ._measurements import Measurements as Measurements
from ._measurements import check_measurements as check_measurements
from ._measurements import measurement_columns as measurement_columns
from ._measurements import read_measurements as read_measurements
from ._measurements import write_measurements as write_measurements
from ._mjcf import to_mjcf as to_mjcf
from ._opencr_config import OpenCRRobot as OpenCRRobot
from ._opencr_config import opencr_example_dir as opencr_example_dir
from ._opencr_config import read_opencr_config as read_opencr_config
from ._opencr_config import read_opencr_marker as read_opencr_marker
from ._opencr_recording import OpenCRRecording as OpenCRRecording
from ._opencr_recording import OpenCRSession as OpenCRSession
from ._opencr_recording import read_opencr_recording as read_opencr_recording
from ._opencr_recording import read_opencr_session as read_opencr_session
from ._opencr_recording import servo_map as servo_map
from ._robot_files import load_robot as load_robot
from ._robot_files import save_robot as save_robot
from ._tables import dynamics_columns as dynamics_columns
from ._tables import sweep_columns as sweep_columns
from ._tables import write_dynamics_csv as write_dynamics_csv
from ._tables import write_sweep_csv as write_sweep_csv
