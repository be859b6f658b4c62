"""Names vulture reports as unused that are used dynamically (tests/test_code_health.py).
Each group says who uses them; nothing else belongs here."""
# ruff: noqa: B018, F821
# isort: skip_file

# Dataclass fields read by name: StepperParams.vector() packs fields by their names
# (controllers.layout.PARAM_INDEX), configs and sizes go through dataclasses.asdict, and
# Calibration/RunSummary through to_dict().
pp_hold
lift_reflex_range
trace_synapse
range_bias
eligibility_none
reflex_height_u
stride_sd_m
stride_length_m
course_trials
single_trials
test_trials

# Callbacks a framework calls: dm_control's base.Task, argparse, stable-baselines3's
# BaseCallback, importlib's MetaPathFinder protocol, numba's @intrinsic signature.
_.initialize_episode
_.before_step
_.after_step
_.get_observation
_.get_reward
_.get_termination
_._print_message
_._on_step
target
typingctx
signature

# Attributes set on MuJoCo's MjSpec objects and on foxglove protobuf messages: the C++ and
# protobuf objects read them.
_.forcerange
_.ctrlrange
_.disableflags
_.objtype
_.objname
_.reftype
_.refname
_.bottom_scale
_.top_scale

# stable-baselines3's VecEnv and Gymnasium's VectorEnv interface (learners/sb3_vec.py,
# env/vector.py): the libraries call these.
_.step_async
_.step_wait
_.get_attr
_.set_attr
_.env_method
_.env_is_wrapped
wrapper_class
_.get_images
_.close_extras

# SteppingVectorEnv._totals: its rows are each leg's Episode.totals (vector._bind), read by
# Episode.episode_return, so the in-place sum is live; vulture sees only the attribute.
_._totals

# The import system reads a module's __loader__ (cli.held_imports gives the package its own
# loader back once the held import ends).
_.__loader__

# Slots of a named layout that no code reads but that hold their place in an array another
# library fills: MuJoCo's contact-sensor data (sim.sensing.CONTACT, mjCONDATA order).
force_t1
force_t2
normal_x
normal_y

# numba's event Listener interface: numba calls them around every compilation
# (cli.held_imports holds the signals there).
_.on_start
_.on_end

# A module-level __getattr__ (PEP 562): the import system calls it for a name the module does
# not define (sim.native.MJ_STEP, looked up when first imported, MuJoCo's library with it).
__getattr__
