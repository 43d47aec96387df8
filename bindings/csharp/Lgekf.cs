// lgekf: an Extended Kalman Filter on matrix Lie groups for human motion — C# bindings.
//
// P/Invoke over the C API (include/lgekf.h), usable from Unity and .NET: put liblgekf.so /
// lgekf.dll / liblgekf.dylib where the runtime finds native plugins (Unity: Assets/Plugins; mono:
// next to the executable or on LD_LIBRARY_PATH). Handles are SafeHandles; Model and Filter are
// IDisposable. Every failing call throws LgekfException with the status and the library's
// message, and leaves the filter unchanged. Arrays are double[]: positions x, y, z per marker,
// matrices row-major, quaternions (w, x, y, z), SI units, z-up world (see the header).
//
// Threads: a Model is immutable and may be shared; a Filter is used by one thread at a time.
//
// At load (the first call into the library) the native lgekf_abi_version() must equal
// Library.AbiVersion, the header's LGEKF_ABI_VERSION these declarations follow; otherwise that
// first call throws AbiMismatchException (wrapped in the TypeInitializationException of the
// runtime's type initialiser; see its InnerException).
using System;
using System.Runtime.InteropServices;
using System.Text;

namespace Lgekf
{
    /// <summary>lgekf_status: 0 is success.</summary>
    public enum Status
    {
        Ok = 0,
        NullPointer = 1,
        SizeMismatch = 2,
        NonFinite = 3,
        InvalidDt = 4,
        InvalidConfig = 5,
        UnknownName = 6,
        IndexOutOfRange = 7,
        InvalidUrdf = 8,
        InvalidLayout = 9,
        IoError = 10,
        InvalidArgument = 11,
        NotPositiveDefinite = 12,
        NotEnoughMarkers = 13,
        Poisoned = 14,
        Panic = 15,
        NumericalFailure = 16,
    }

    public enum JointKind { Fixed = 0, Revolute = 1, Prismatic = 2, Spherical = 3, Floating = 4 }

    public enum Representation { Lie = 0, Euler = 1 }

    public enum EulerOrder { XYZ = 0, XZY = 1, YXZ = 2, YZX = 3, ZXY = 4, ZYX = 5 }

    public enum MarkerUpdate { Ekf = 0, Ukf = 1 }

    public enum MarkerStatus { Used = 0, Occluded = 1, Rejected = 2 }

    /// <summary>A failed lgekf call: the status and the library's message.</summary>
    public class LgekfException : Exception
    {
        public Status Status { get; private set; }

        public LgekfException(Status status, string message) : base(status + ": " + message)
        {
            Status = status;
        }
    }

    /// <summary>The native library does not implement the C ABI this binding was written for.</summary>
    public class AbiMismatchException : Exception
    {
        public AbiMismatchException(string message) : base(message) { }
    }

    /// <summary>lgekf_config: filter settings in SI units. Start from Config.Default().</summary>
    [StructLayout(LayoutKind.Sequential)]
    public struct Config
    {
        public Representation Representation;
        public EulerOrder EulerOrder;
        public MarkerUpdate MarkerUpdate;
        public uint MarkerIterations;
        public double MarkerStd;
        public double GyroStd;
        public double AccelStd;
        public double JerkRotation;
        public double JerkTranslation;
        public double InitialPositionStd;
        public double InitialVelocityStd;
        public double InitialAccelerationStd;
        public double GateChi2;
        public double GravityX;
        public double GravityY;
        public double GravityZ;
        /// <summary>1 (default): adapt jerk and marker σ online; 0: keep them fixed.</summary>
        public uint AdaptNoise;
        /// <summary>Plausibility bound on marker coordinates and set-state translations, m (default 1e4).</summary>
        public double MaxAbsCoordinate;
        /// <summary>Plausibility bound on gyroscope samples and set-state rates (default 1e5).</summary>
        public double MaxAbsRate;
        /// <summary>Plausibility bound on accelerometer samples, m/s² (default 1e4).</summary>
        public double MaxAbsAccel;
        /// <summary>Longest dt Predict accepts, s (default 1).</summary>
        public double MaxDt;
        /// <summary>1 (default): re-initialise from the markers when lost; 0: never.</summary>
        public uint AutoReinit;
        /// <summary>Total occlusion after which the next frame re-initialises, s (default 0.5).</summary>
        public double ReinitOcclusion;
        /// <summary>Mean NIS per coordinate above which the filter counts as lost (default 100).</summary>
        public double ReinitNis;
        /// <summary>How long the NIS must stay above ReinitNis, s (default 0.25).</summary>
        public double ReinitNisTime;
        /// <summary>UKF sigma points: 0 (default) 2n cubature points; κ &gt; 0 adds the centre (2n+1).</summary>
        public double UkfKappa;
        /// <summary>1 (default): IMU updates keep the whole-body heading's variance (IMUs cannot see it); 0: textbook EKF.</summary>
        public uint HeadingConsistent;
        /// <summary>1 (default): estimate a gyroscope bias per IMU as state; 0: none.</summary>
        public uint EstimateGyroBias;
        /// <summary>Random-walk intensity of the gyroscope bias, rad/s/√s (default 1e-3).</summary>
        public double GyroBiasWalk;
        /// <summary>Initial σ of every gyroscope bias coordinate, rad/s (default 0.02).</summary>
        public double InitialGyroBiasStd;
        /// <summary>Correlation time of the floating base's linear acceleration, s (default 0.1; +∞: white jerk).</summary>
        public double BaseAccelTimeConstant;
        /// <summary>Correlation time of the floating base's linear velocity, s (default 2; +∞: constant velocity).</summary>
        public double BaseVelocityTimeConstant;

        /// <summary>The library defaults (human motion at 30–120 Hz).</summary>
        public static Config Default()
        {
            Config c;
            Native.Check(Native.lgekf_config_default(out c));
            return c;
        }
    }

    /// <summary>A joint: its coordinates are [Offset, Offset + Dof) of every per-dof array.</summary>
    public struct Joint
    {
        public string Name;
        public JointKind Kind;
        public int Dof;
        public int Offset;
        public int Parent;
        public int Child;
    }

    /// <summary>Rank test of the stacked marker Jacobian (paper eq. 24).</summary>
    public class ObservabilityReport
    {
        public int Rank;
        public int Dof;
        public double[] SingularValues;
        public string[] UnobservableJoints;
        public string[] MarkersOnAxes;
    }

    /// <summary>Observability of markers and IMUs from the Lie derivatives of their measurements
    /// (paper eq. 24 with gyroscopes and accelerometers): rank over the positions and the state,
    /// and what the layout cannot see, in words (e.g. "whole-body heading ...").</summary>
    public class SensorObservabilityReport
    {
        public int Rank;
        public int Dof;
        public int StateRank;
        public double[] SingularValues;
        public string[] UnobservableJoints;
        public string[] Directions;
    }

    public sealed class ModelHandle : SafeHandle
    {
        public ModelHandle() : base(IntPtr.Zero, true) { }

        public override bool IsInvalid { get { return handle == IntPtr.Zero; } }

        protected override bool ReleaseHandle()
        {
            Native.lgekf_model_destroy(handle);
            return true;
        }
    }

    public sealed class FilterHandle : SafeHandle
    {
        public FilterHandle() : base(IntPtr.Zero, true) { }

        public override bool IsInvalid { get { return handle == IntPtr.Zero; } }

        protected override bool ReleaseHandle()
        {
            Native.lgekf_destroy(handle);
            return true;
        }
    }

    internal static class Native
    {
        private const string Lib = "lgekf";
        private const CallingConvention C = CallingConvention.Cdecl;

        /// <summary>Runs before the first call into the library: checks its C ABI version.</summary>
        static Native()
        {
            uint found;
            try
            {
                found = lgekf_abi_version();
            }
            catch (EntryPointNotFoundException)
            {
                throw new AbiMismatchException("lgekf: the native library has no lgekf_abi_version(): it is a "
                    + "liblgekf older than this binding, which needs C ABI version " + Library.AbiVersion
                    + "; use the library built from the same lgekf release as the binding");
            }
            Library.CheckAbi(found);
        }

        internal static void Check(int status)
        {
            if (status != 0)
            {
                throw new LgekfException((Status)status, Utf8(lgekf_last_error_message()));
            }
        }

        /// <summary>A NUL-terminated UTF-8 copy of a string (null stays null).</summary>
        internal static byte[] Utf8(string s)
        {
            if (s == null) return null;
            byte[] raw = Encoding.UTF8.GetBytes(s);
            byte[] z = new byte[raw.Length + 1];
            Array.Copy(raw, z, raw.Length);
            return z;
        }

        /// <summary>Reads a NUL-terminated UTF-8 string owned by the library.</summary>
        internal static string Utf8(IntPtr p)
        {
            if (p == IntPtr.Zero) return null;
            int n = 0;
            while (Marshal.ReadByte(p, n) != 0) n++;
            byte[] bytes = new byte[n];
            Marshal.Copy(p, bytes, 0, n);
            return Encoding.UTF8.GetString(bytes);
        }

        internal static UIntPtr Len(Array a) { return new UIntPtr(a == null ? 0u : (uint)a.Length); }

        [DllImport(Lib, CallingConvention = C)] internal static extern IntPtr lgekf_version();
        [DllImport(Lib, CallingConvention = C)] internal static extern uint lgekf_abi_version();
        [DllImport(Lib, CallingConvention = C)] internal static extern IntPtr lgekf_last_error_message();
        [DllImport(Lib, CallingConvention = C)] internal static extern IntPtr lgekf_status_string(int status);

        [DllImport(Lib, CallingConvention = C)]
        internal static extern int lgekf_model_from_urdf_string(byte[] urdf, byte[] layoutJson, uint flags, out ModelHandle model);
        [DllImport(Lib, CallingConvention = C)]
        internal static extern int lgekf_model_from_urdf_file(byte[] urdfPath, byte[] layoutPath, uint flags, out ModelHandle model);
        [DllImport(Lib, CallingConvention = C)]
        internal static extern int lgekf_model_from_osim_file(byte[] osimPath, byte[] markerSetPath, out ModelHandle model);
        [DllImport(Lib, CallingConvention = C)] internal static extern void lgekf_model_destroy(IntPtr model);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_model_dof(ModelHandle m, out UIntPtr dof);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_model_representation(ModelHandle m, out int r);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_model_joint_count(ModelHandle m, out UIntPtr n);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_model_joint_name(ModelHandle m, UIntPtr i, out IntPtr name);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_model_joint_kind(ModelHandle m, UIntPtr i, out int kind);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_model_joint_dof(ModelHandle m, UIntPtr i, out UIntPtr dof);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_model_joint_offset(ModelHandle m, UIntPtr i, out UIntPtr offset);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_model_joint_links(ModelHandle m, UIntPtr i, out UIntPtr parent, out UIntPtr child);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_model_joint_index(ModelHandle m, byte[] name, out UIntPtr index);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_model_link_count(ModelHandle m, out UIntPtr n);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_model_link_name(ModelHandle m, UIntPtr i, out IntPtr name);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_model_link_index(ModelHandle m, byte[] name, out UIntPtr index);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_model_marker_count(ModelHandle m, out UIntPtr n);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_model_marker_name(ModelHandle m, UIntPtr i, out IntPtr name);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_model_marker_index(ModelHandle m, byte[] name, out UIntPtr index);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_model_imu_count(ModelHandle m, out UIntPtr n);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_model_imu_name(ModelHandle m, UIntPtr i, out IntPtr name);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_model_imu_index(ModelHandle m, byte[] name, out UIntPtr index);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_model_lie_joint_count(ModelHandle m, out UIntPtr n);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_model_lie_joint_name(ModelHandle m, UIntPtr i, out IntPtr name);
        [DllImport(Lib, CallingConvention = C)]
        internal static extern int lgekf_model_forward_kinematics(ModelHandle m, double[] q, UIntPtr qLen, [Out] double[] worldTLink, UIntPtr len);
        [DllImport(Lib, CallingConvention = C)]
        internal static extern int lgekf_model_marker_positions(ModelHandle m, double[] q, UIntPtr qLen, [Out] double[] xyz, UIntPtr len);
        [DllImport(Lib, CallingConvention = C)]
        internal static extern int lgekf_model_observability(ModelHandle m, double[] q, UIntPtr qLen, byte[] useMarkers, UIntPtr useLen,
            out UIntPtr rank, [Out] double[] sv, UIntPtr svLen, [Out] byte[] jointUnobservable, UIntPtr juLen,
            [Out] byte[] markerOnAxis, UIntPtr maLen);

        [DllImport(Lib, CallingConvention = C)]
        internal static extern int lgekf_model_sensor_observability(ModelHandle m, double[] q, UIntPtr qLen, double[] omega, UIntPtr omegaLen,
            double[] alpha, UIntPtr alphaLen, byte[] useMarkers, UIntPtr useMarkersLen, byte[] useImus, UIntPtr useImusLen,
            double[] gravity, UIntPtr gravityLen, out UIntPtr rank, out UIntPtr stateRank, [Out] double[] sv, UIntPtr svLen,
            [Out] byte[] jointUnobservable, UIntPtr juLen, [Out] byte[] descriptions, UIntPtr descriptionsLen, out UIntPtr needed);

        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_config_default(out Config config);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_create(ModelHandle m, ref Config config, out FilterHandle filter);
        [DllImport(Lib, CallingConvention = C)] internal static extern void lgekf_destroy(IntPtr filter);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_filter_model(FilterHandle f, out ModelHandle model);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_filter_dof(FilterHandle f, out UIntPtr dof);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_predict(FilterHandle f, double dt);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_update_markers(FilterHandle f, double[] xyz, UIntPtr len, out UIntPtr used);
        [DllImport(Lib, CallingConvention = C)]
        internal static extern int lgekf_update_imu(FilterHandle f, double[] gyro, UIntPtr gyroLen, double[] accel, UIntPtr accelLen, out UIntPtr used);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_initialize_from_markers(FilterHandle f, double[] xyz, UIntPtr len);
        [DllImport(Lib, CallingConvention = C)]
        internal static extern int lgekf_get_state(FilterHandle f, [Out] double[] q, UIntPtr qLen, [Out] double[] omega, UIntPtr wLen, [Out] double[] alpha, UIntPtr aLen);
        [DllImport(Lib, CallingConvention = C)]
        internal static extern int lgekf_set_state(FilterHandle f, double[] q, UIntPtr qLen, double[] omega, UIntPtr wLen, double[] alpha, UIntPtr aLen,
            double[] covariance, UIntPtr covLen);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_get_velocities(FilterHandle f, [Out] double[] v, UIntPtr len);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_get_accelerations(FilterHandle f, [Out] double[] v, UIntPtr len);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_get_covariance(FilterHandle f, [Out] double[] v, UIntPtr len);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_get_joint_rotations(FilterHandle f, [Out] double[] v, UIntPtr len);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_get_joint_quaternions(FilterHandle f, [Out] double[] v, UIntPtr len);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_get_predicted_markers(FilterHandle f, [Out] double[] v, UIntPtr len);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_get_marker_nis(FilterHandle f, [Out] double[] v, UIntPtr len);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_get_marker_status(FilterHandle f, [Out] int[] v, UIntPtr len);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_get_gate_suspended(FilterHandle f, out byte suspended);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_get_reinit_count(FilterHandle f, out ulong count);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_get_reinitialized(FilterHandle f, out byte reinitialized);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_get_imu_nis(FilterHandle f, out double nis);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_get_gyro_bias(FilterHandle f, [Out] double[] b, UIntPtr len);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_set_gyro_bias(FilterHandle f, double[] b, UIntPtr len, double std);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_set_marker_weights(FilterHandle f, double[] w, UIntPtr len);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_get_marker_weights(FilterHandle f, [Out] double[] w, UIntPtr len);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_initialize_gyro_bias_from_still(FilterHandle f, double[] gyro, UIntPtr len, out UIntPtr imus);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_initialize_gyro_bias_from_first_still(FilterHandle f, double[] gyro, double[] accel, UIntPtr len, double dt, out UIntPtr start, out UIntPtr end);
        [DllImport(Lib, CallingConvention = C)] internal static extern int lgekf_filter_state_dim(FilterHandle f, out UIntPtr dim);
    }

    /// <summary>An immutable skeleton with its markers and IMUs.</summary>
    public sealed class Model : IDisposable
    {
        public const uint FloatingBase = 1;
        public const uint NoFusion = 2;

        internal readonly ModelHandle Handle;

        public int Dof { get; private set; }
        public Representation Representation { get; private set; }
        public Joint[] Joints { get; private set; }
        public string[] JointNames { get; private set; }
        public string[] LinkNames { get; private set; }
        public string[] MarkerNames { get; private set; }
        public string[] ImuNames { get; private set; }
        /// <summary>Joints of the Lie form: the order of JointRotations/JointQuaternions.</summary>
        public string[] LieJointNames { get; private set; }

        internal Model(ModelHandle handle)
        {
            Handle = handle;
            UIntPtr n;
            Native.Check(Native.lgekf_model_dof(Handle, out n));
            Dof = (int)n;
            int rep;
            Native.Check(Native.lgekf_model_representation(Handle, out rep));
            Representation = (Representation)rep;
            JointNames = Names(Native.lgekf_model_joint_count, Native.lgekf_model_joint_name);
            LinkNames = Names(Native.lgekf_model_link_count, Native.lgekf_model_link_name);
            MarkerNames = Names(Native.lgekf_model_marker_count, Native.lgekf_model_marker_name);
            ImuNames = Names(Native.lgekf_model_imu_count, Native.lgekf_model_imu_name);
            LieJointNames = Names(Native.lgekf_model_lie_joint_count, Native.lgekf_model_lie_joint_name);
            Joints = new Joint[JointNames.Length];
            for (int i = 0; i < Joints.Length; i++)
            {
                UIntPtr ui = new UIntPtr((uint)i), dof, offset, parent, child;
                int kind;
                Native.Check(Native.lgekf_model_joint_kind(Handle, ui, out kind));
                Native.Check(Native.lgekf_model_joint_dof(Handle, ui, out dof));
                Native.Check(Native.lgekf_model_joint_offset(Handle, ui, out offset));
                Native.Check(Native.lgekf_model_joint_links(Handle, ui, out parent, out child));
                Joints[i] = new Joint
                {
                    Name = JointNames[i], Kind = (JointKind)kind, Dof = (int)dof, Offset = (int)offset,
                    Parent = (int)parent, Child = (int)child,
                };
            }
        }

        private delegate int CountFn(ModelHandle m, out UIntPtr n);
        private delegate int NameFn(ModelHandle m, UIntPtr i, out IntPtr name);

        private string[] Names(CountFn count, NameFn name)
        {
            UIntPtr n;
            Native.Check(count(Handle, out n));
            string[] names = new string[(int)n];
            for (int i = 0; i < names.Length; i++)
            {
                IntPtr p;
                Native.Check(name(Handle, new UIntPtr((uint)i), out p));
                names[i] = Native.Utf8(p);
            }
            return names;
        }

        /// <summary>Loads URDF text with an optional JSON sensor layout (null for none).</summary>
        public static Model FromUrdfString(string urdf, string layoutJson = null, uint flags = 0)
        {
            ModelHandle h;
            Native.Check(Native.lgekf_model_from_urdf_string(Native.Utf8(urdf), Native.Utf8(layoutJson), flags, out h));
            return new Model(h);
        }

        /// <summary>Loads a URDF file with an optional JSON sensor-layout file.</summary>
        public static Model FromUrdfFile(string urdfPath, string layoutPath = null, uint flags = 0)
        {
            ModelHandle h;
            Native.Check(Native.lgekf_model_from_urdf_file(Native.Utf8(urdfPath), Native.Utf8(layoutPath), flags, out h));
            return new Model(h);
        }

        /// <summary>Loads an OpenSim 4 or 3.x .osim model, optionally adding an OpenSim marker-set XML.</summary>
        public static Model FromOsimFile(string osimPath, string markerSetPath = null)
        {
            ModelHandle h;
            Native.Check(Native.lgekf_model_from_osim_file(Native.Utf8(osimPath), Native.Utf8(markerSetPath), out h));
            return new Model(h);
        }

        private delegate int IndexFn(ModelHandle m, byte[] name, out UIntPtr index);

        private int Index(IndexFn fn, string name)
        {
            UIntPtr i;
            Native.Check(fn(Handle, Native.Utf8(name), out i));
            return (int)i;
        }

        public int JointIndex(string name) { return Index(Native.lgekf_model_joint_index, name); }
        public int LinkIndex(string name) { return Index(Native.lgekf_model_link_index, name); }
        public int MarkerIndex(string name) { return Index(Native.lgekf_model_marker_index, name); }
        public int ImuIndex(string name) { return Index(Native.lgekf_model_imu_index, name); }

        /// <summary>World pose of every link at positions q: 16 per link, row-major 4×4.</summary>
        public double[] ForwardKinematics(double[] q)
        {
            double[] out_ = new double[16 * LinkNames.Length];
            Native.Check(Native.lgekf_model_forward_kinematics(Handle, q, Native.Len(q), out_, Native.Len(out_)));
            return out_;
        }

        /// <summary>World position of every marker at positions q: x, y, z per marker.</summary>
        public double[] MarkerPositions(double[] q)
        {
            double[] out_ = new double[3 * MarkerNames.Length];
            Native.Check(Native.lgekf_model_marker_positions(Handle, q, Native.Len(q), out_, Native.Len(out_)));
            return out_;
        }

        /// <summary>Observability of the marker set at q (all markers, or those flagged in use).</summary>
        public ObservabilityReport Observability(double[] q, bool[] use = null)
        {
            byte[] useBytes = null;
            if (use != null)
            {
                useBytes = new byte[use.Length];
                for (int i = 0; i < use.Length; i++) useBytes[i] = use[i] ? (byte)1 : (byte)0;
            }
            UIntPtr rank;
            double[] sv = new double[Dof];
            byte[] ju = new byte[JointNames.Length];
            byte[] ma = new byte[MarkerNames.Length];
            Native.Check(Native.lgekf_model_observability(Handle, q, Native.Len(q), useBytes, Native.Len(useBytes),
                out rank, sv, Native.Len(sv), ju, Native.Len(ju), ma, Native.Len(ma)));
            return new ObservabilityReport
            {
                Rank = (int)rank, Dof = Dof, SingularValues = sv,
                UnobservableJoints = Flagged(JointNames, ju), MarkersOnAxes = Flagged(MarkerNames, ma),
            };
        }

        /// <summary>Observability of the markers and IMUs at q with rates omega, alpha (null = at rest),
        /// sensors selected by the masks (null = all).</summary>
        public SensorObservabilityReport SensorObservability(double[] q, double[] omega = null, double[] alpha = null,
            bool[] useMarkers = null, bool[] useImus = null)
        {
            byte[] um = Bytes(useMarkers), ui = Bytes(useImus);
            UIntPtr rank, stateRank, needed;
            Native.Check(Native.lgekf_model_sensor_observability(Handle, q, Native.Len(q), omega, Native.Len(omega),
                alpha, Native.Len(alpha), um, Native.Len(um), ui, Native.Len(ui), null, UIntPtr.Zero,
                out rank, out stateRank, null, UIntPtr.Zero, null, UIntPtr.Zero, null, UIntPtr.Zero, out needed));
            double[] sv = new double[3 * Dof];
            byte[] ju = new byte[JointNames.Length];
            byte[] text = new byte[(int)needed];
            Native.Check(Native.lgekf_model_sensor_observability(Handle, q, Native.Len(q), omega, Native.Len(omega),
                alpha, Native.Len(alpha), um, Native.Len(um), ui, Native.Len(ui), null, UIntPtr.Zero,
                out rank, out stateRank, sv, Native.Len(sv), ju, Native.Len(ju), text, Native.Len(text), out needed));
            string joined = System.Text.Encoding.UTF8.GetString(text, 0, text.Length - 1);
            return new SensorObservabilityReport
            {
                Rank = (int)rank, Dof = Dof, StateRank = (int)stateRank, SingularValues = sv,
                UnobservableJoints = Flagged(JointNames, ju),
                Directions = joined.Length == 0 ? new string[0] : joined.Split('\n'),
            };
        }

        private static byte[] Bytes(bool[] flags)
        {
            if (flags == null) return null;
            byte[] b = new byte[flags.Length];
            for (int i = 0; i < flags.Length; i++) b[i] = flags[i] ? (byte)1 : (byte)0;
            return b;
        }

        private static string[] Flagged(string[] names, byte[] flags)
        {
            var list = new System.Collections.Generic.List<string>();
            for (int i = 0; i < names.Length; i++) if (flags[i] != 0) list.Add(names[i]);
            return list.ToArray();
        }

        public void Dispose() { Handle.Dispose(); }
    }

    /// <summary>An LG-EKF (or Euler EKF / UKF) over a model. One thread at a time.</summary>
    public sealed class Filter : IDisposable
    {
        private readonly FilterHandle handle;

        /// <summary>The model the filter runs on (the Euler form for an Euler filter).</summary>
        public Model Model { get; private set; }
        public int Dof { get; private set; }
        /// <summary>State dimension: 3·Dof, plus 3·imus with the gyroscope bias state.</summary>
        public int StateDim
        {
            get
            {
                UIntPtr n;
                Native.Check(Native.lgekf_filter_state_dim(handle, out n));
                return (int)n;
            }
        }

        /// <summary>Gyroscope bias estimates, 3 per IMU (rad/s, sensor frame); empty without bias state.</summary>
        public double[] GyroBias { get { return Get(Native.lgekf_get_gyro_bias, StateDim - 3 * Dof); } }

        /// <summary>Per-marker weights (1 by default): σᵢ = marker_std/√wᵢ; 0 ignores the marker.</summary>
        public double[] MarkerWeights { get { return Get(Native.lgekf_get_marker_weights, Model.MarkerNames.Length); } }

        /// <summary>Sets the per-marker weights (model marker order).</summary>
        public void SetMarkerWeights(double[] weights)
        {
            Native.Check(Native.lgekf_set_marker_weights(handle, weights, (UIntPtr)weights.Length));
        }

        /// <summary>Replaces the bias mean; with std &gt; 0 also its covariance std²·I.</summary>
        public void SetGyroBias(double[] bias, double std = 0.0)
        {
            Native.Check(Native.lgekf_set_gyro_bias(handle, bias, (UIntPtr)bias.Length, std));
        }

        /// <summary>Bias = mean gyro over a still window (frames × 3·imus); returns the IMUs set.</summary>
        public int InitializeGyroBiasFromStill(double[] gyro)
        {
            UIntPtr n;
            Native.Check(Native.lgekf_initialize_gyro_bias_from_still(handle, gyro, (UIntPtr)gyro.Length, out n));
            return (int)n;
        }

        /// <summary>Biases from the first still period of whole recordings (frames × 3·imus each, dt the sample interval): false when there is none (nothing changed), else its frames start..end.</summary>
        public bool InitializeGyroBiasFromFirstStill(double[] gyro, double[] accel, double dt, out int start, out int end)
        {
            if (gyro.Length != accel.Length) throw new ArgumentException("gyro and accel must have the same length");
            UIntPtr s, e;
            Native.Check(Native.lgekf_initialize_gyro_bias_from_first_still(handle, gyro, accel, (UIntPtr)gyro.Length, dt, out s, out e));
            start = (int)s;
            end = (int)e;
            return end > start;
        }

        public Filter(Model model, Config config)
        {
            Native.Check(Native.lgekf_create(model.Handle, ref config, out handle));
            ModelHandle mh;
            Native.Check(Native.lgekf_filter_model(handle, out mh));
            Model = new Model(mh);
            Dof = Model.Dof;
        }

        public Filter(Model model) : this(model, Config.Default()) { }

        public void Predict(double dt) { Native.Check(Native.lgekf_predict(handle, dt)); }

        /// <summary>Marker update: x, y, z per marker (m), NaN = occluded. Returns markers used.</summary>
        public int UpdateMarkers(double[] xyz)
        {
            UIntPtr used;
            Native.Check(Native.lgekf_update_markers(handle, xyz, Native.Len(xyz), out used));
            return (int)used;
        }

        /// <summary>IMU update: 3 gyro (rad/s) and 3 accelerometer (m/s²) values per IMU.</summary>
        public int UpdateImu(double[] gyro, double[] accel)
        {
            UIntPtr used;
            Native.Check(Native.lgekf_update_imu(handle, gyro, Native.Len(gyro), accel, Native.Len(accel), out used));
            return (int)used;
        }

        public void InitializeFromMarkers(double[] xyz)
        {
            Native.Check(Native.lgekf_initialize_from_markers(handle, xyz, Native.Len(xyz)));
        }

        /// <summary>Positions (per-joint tangent logs), body-frame velocities and accelerations.</summary>
        public void GetState(out double[] q, out double[] omega, out double[] alpha)
        {
            double[] a = new double[Dof], b = new double[Dof], c = new double[Dof];
            Native.Check(Native.lgekf_get_state(handle, a, Native.Len(a), b, Native.Len(b), c, Native.Len(c)));
            q = a;
            omega = b;
            alpha = c;
        }

        /// <summary>Replaces the mean and, when given, the covariance (n×n row-major).</summary>
        public void SetState(double[] q, double[] omega, double[] alpha, double[] covariance = null)
        {
            Native.Check(Native.lgekf_set_state(handle, q, Native.Len(q), omega, Native.Len(omega), alpha, Native.Len(alpha),
                covariance, Native.Len(covariance)));
        }

        private delegate int GetFn(FilterHandle f, double[] v, UIntPtr len);

        private double[] Get(GetFn fn, int n)
        {
            double[] v = new double[n];
            Native.Check(fn(handle, v, Native.Len(v)));
            return v;
        }

        public double[] Velocities { get { return Get(Native.lgekf_get_velocities, Dof); } }
        public double[] Accelerations { get { return Get(Native.lgekf_get_accelerations, Dof); } }
        /// <summary>Tangent covariance, StateDim × StateDim row-major, order [θ; ω; α; b].</summary>
        public double[] Covariance { get { return Get(Native.lgekf_get_covariance, StateDim * StateDim); } }
        /// <summary>9 per Lie joint (Model.LieJointNames), row-major 3×3.</summary>
        public double[] JointRotations() { return Get(Native.lgekf_get_joint_rotations, 9 * Model.LieJointNames.Length); }
        /// <summary>4 per Lie joint, (w, x, y, z).</summary>
        public double[] JointQuaternions() { return Get(Native.lgekf_get_joint_quaternions, 4 * Model.LieJointNames.Length); }
        public double[] PredictedMarkers() { return Get(Native.lgekf_get_predicted_markers, 3 * Model.MarkerNames.Length); }
        public double[] MarkerNis { get { return Get(Native.lgekf_get_marker_nis, Model.MarkerNames.Length); } }

        public MarkerStatus[] MarkerStatus
        {
            get
            {
                int[] raw = new int[Model.MarkerNames.Length];
                Native.Check(Native.lgekf_get_marker_status(handle, raw, Native.Len(raw)));
                MarkerStatus[] s = new MarkerStatus[raw.Length];
                for (int i = 0; i < raw.Length; i++) s[i] = (MarkerStatus)raw[i];
                return s;
            }
        }

        public bool GateSuspended
        {
            get
            {
                byte b;
                Native.Check(Native.lgekf_get_gate_suspended(handle, out b));
                return b != 0;
            }
        }

        /// <summary>Automatic re-initialisations so far (the filter was lost and restarted itself).</summary>
        public ulong ReinitCount
        {
            get
            {
                ulong n;
                Native.Check(Native.lgekf_get_reinit_count(handle, out n));
                return n;
            }
        }

        /// <summary>True if the last marker update re-initialised the filter from its frame.</summary>
        public bool Reinitialized
        {
            get
            {
                byte b;
                Native.Check(Native.lgekf_get_reinitialized(handle, out b));
                return b != 0;
            }
        }

        public double ImuNis
        {
            get
            {
                double v;
                Native.Check(Native.lgekf_get_imu_nis(handle, out v));
                return v;
            }
        }

        public void Dispose()
        {
            handle.Dispose();
            if (Model != null) Model.Dispose();
        }
    }

    public static class Library
    {
        /// <summary>The C ABI these declarations follow: LGEKF_ABI_VERSION of include/lgekf.h.</summary>
        public const uint AbiVersion = 3;

        /// <summary>Version of the loaded native library, e.g. "0.1.0".</summary>
        public static string Version { get { return Native.Utf8(Native.lgekf_version()); } }

        /// <summary>C ABI version of the loaded native library (checked equal to AbiVersion at load).</summary>
        public static uint NativeAbiVersion { get { return Native.lgekf_abi_version(); } }

        /// <summary>Throws AbiMismatchException unless a library's C ABI version equals AbiVersion.</summary>
        public static void CheckAbi(uint found)
        {
            if (found != AbiVersion)
            {
                throw new AbiMismatchException("lgekf: the native library has C ABI version " + found
                    + ", but this binding needs version " + AbiVersion
                    + "; use the library built from the same lgekf release as the binding");
            }
        }

        public static string StatusName(Status s) { return Native.Utf8(Native.lgekf_status_string((int)s)); }
    }
}
