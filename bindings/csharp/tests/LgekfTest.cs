// Console test of the C# bindings (built with mono's mcs, run with mono under ctest): the flow
// on a small arm, the gimbal-lock scenario (DESIGN §5.1) and bad inputs with the state compared.
using System;
using Lgekf;

public static class LgekfTest
{
    const string ArmUrdf =
        "<robot name=\"arm\"><link name=\"torso\"/><link name=\"upper\"/><link name=\"fore\"/>" +
        "<joint name=\"shoulder\" type=\"spherical\"><parent link=\"torso\"/><child link=\"upper\"/></joint>" +
        "<joint name=\"elbow\" type=\"continuous\"><origin xyz=\"0 0 -0.3\"/><axis xyz=\"0 1 0\"/>" +
        "<parent link=\"upper\"/><child link=\"fore\"/></joint></robot>";

    const string ArmLayout =
        "{\"markers\": [" +
        "{\"name\": \"u1\", \"link\": \"upper\", \"position\": [0.04, 0.0, -0.05]}," +
        "{\"name\": \"u2\", \"link\": \"upper\", \"position\": [0.0, 0.05, -0.15]}," +
        "{\"name\": \"u3\", \"link\": \"upper\", \"position\": [-0.04, 0.0, -0.25]}," +
        "{\"name\": \"f1\", \"link\": \"fore\", \"position\": [0.04, 0.0, -0.05]}," +
        "{\"name\": \"f2\", \"link\": \"fore\", \"position\": [0.0, 0.04, -0.15]}," +
        "{\"name\": \"f3\", \"link\": \"fore\", \"position\": [-0.03, 0.0, -0.28]}]," +
        "\"imus\": [{\"name\": \"fore_imu\", \"link\": \"fore\", \"position\": [0.0, 0.03, -0.1]}]}";

    const string GimbalUrdf =
        "<robot name=\"gimbal\"><link name=\"base\"/><link name=\"body\"/>" +
        "<joint name=\"ball\" type=\"spherical\"><parent link=\"base\"/><child link=\"body\"/></joint></robot>";

    const string GimbalLayout =
        "{\"markers\": [{\"name\": \"m1\", \"link\": \"body\", \"position\": [0.3, 0.0, 0.1]}," +
        "{\"name\": \"m2\", \"link\": \"body\", \"position\": [0.0, 0.2, 0.25]}]}";

    static readonly double[] QTrue = { 0.3, -0.2, 0.5, 0.7 };

    static int passed, failed;

    static void Check(bool cond, string what)
    {
        if (!cond) throw new Exception("check failed: " + what);
    }

    static void Run(string name, Action test)
    {
        try
        {
            test();
            passed++;
            Console.WriteLine("ok   " + name);
        }
        catch (Exception e)
        {
            failed++;
            Console.WriteLine("FAIL " + name + ": " + e);
        }
    }

    static void Fails(Status expected, Action call, string what)
    {
        try
        {
            call();
        }
        catch (LgekfException e)
        {
            Check(e.Status == expected, what + ": got " + e.Status + " expected " + expected);
            Check(e.Message.Length > expected.ToString().Length + 2, what + ": message");
            Console.WriteLine("     " + what + " -> " + e.Message);
            return;
        }
        throw new Exception(what + ": no exception");
    }

    static double[] Rot(double[] axis, double angle)
    {
        double c = Math.Cos(angle), s = Math.Sin(angle), t = 1 - c, x = axis[0], y = axis[1], z = axis[2];
        return new double[] {
            c + x * x * t, x * y * t - z * s, x * z * t + y * s,
            y * x * t + z * s, c + y * y * t, y * z * t - x * s,
            z * x * t - y * s, z * y * t + x * s, c + z * z * t };
    }

    static double[] Mul(double[] a, double[] b)
    {
        double[] r = new double[9];
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++)
                for (int k = 0; k < 3; k++) r[3 * i + j] += a[3 * i + k] * b[3 * k + j];
        return r;
    }

    static double Df(double[] ra, int offset, double[] rb)
    {
        double s = 0;
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++)
            {
                double v = i == j ? 1 : 0;
                for (int k = 0; k < 3; k++) v -= ra[offset + 3 * k + i] * rb[3 * k + j];
                s += v * v;
            }
        return Math.Sqrt(s);
    }

    static double Quintic(double tau)
    {
        double t = Math.Min(Math.Max(tau, 0), 1);
        return t * t * t * (10 - 15 * t + 6 * t * t);
    }

    static double GimbalMaxDf(Representation representation)
    {
        double[][] p = { new double[] { 0.3, 0.0, 0.1 }, new double[] { 0.0, 0.2, 0.25 } };
        Config cfg = Config.Default();
        cfg.Representation = representation;
        cfg.EulerOrder = EulerOrder.XYZ;
        cfg.MarkerStd = 1e-4;
        cfg.JerkRotation = 1e4;
        cfg.InitialPositionStd = cfg.InitialVelocityStd = cfg.InitialAccelerationStd = 1e-3;
        double worst = 0;
        using (Model m = Model.FromUrdfString(GimbalUrdf, GimbalLayout))
        using (Filter f = new Filter(m, cfg))
        {
            for (int k = 1; k <= 200; k++)
            {
                double t = 0.01 * k;
                double[] r = Mul(Rot(new double[] { 0, 0, 1 }, Math.PI / 2 * Quintic(t - 1)),
                                 Rot(new double[] { 0, 1, 0 }, Math.PI / 2 * Quintic(t)));
                double[] z = new double[6];
                for (int i = 0; i < 2; i++)
                    for (int row = 0; row < 3; row++)
                        z[3 * i + row] = r[3 * row] * p[i][0] + r[3 * row + 1] * p[i][1] + r[3 * row + 2] * p[i][2];
                f.Predict(0.01);
                f.UpdateMarkers(z);
                worst = Math.Max(worst, Df(f.JointRotations(), 0, r));
            }
        }
        return worst;
    }

    static double[] Snapshot(Filter f)
    {
        double[] q, w, a;
        f.GetState(out q, out w, out a);
        double[] P = f.Covariance;
        double[] all = new double[q.Length * 3 + P.Length];
        q.CopyTo(all, 0);
        w.CopyTo(all, q.Length);
        a.CopyTo(all, 2 * q.Length);
        P.CopyTo(all, 3 * q.Length);
        return all;
    }

    static bool Same(double[] a, double[] b)
    {
        if (a.Length != b.Length) return false;
        for (int i = 0; i < a.Length; i++)
            if (BitConverter.DoubleToInt64Bits(a[i]) != BitConverter.DoubleToInt64Bits(b[i])) return false;
        return true;
    }

    public static int Main()
    {
        Run("version", () => Check(Library.Version == "0.1.0" && Library.StatusName(Status.SizeMismatch) == "LGEKF_SIZE_MISMATCH", "version"));
        Run("abi version", () =>
        {
            Check(Library.NativeAbiVersion == Library.AbiVersion, "library ABI = binding ABI");
            Library.CheckAbi(Library.AbiVersion);
            try
            {
                Library.CheckAbi(Library.AbiVersion + 1);
                Check(false, "a different ABI version is refused");
            }
            catch (AbiMismatchException e)
            {
                Check(e.Message.Contains("C ABI version " + (Library.AbiVersion + 1)) && e.Message.Contains("needs version " + Library.AbiVersion), "mismatch message: " + e.Message);
            }
        });

        Run("model queries", () =>
        {
            using (Model m = Model.FromUrdfString(ArmUrdf, ArmLayout))
            {
                Check(m.Dof == 4 && m.Representation == Representation.Lie, "dof");
                Check(m.JointNames.Length == 2 && m.JointNames[1] == "elbow", "joint names");
                Check(m.Joints[0].Kind == JointKind.Spherical && m.Joints[1].Offset == 3 && m.Joints[1].Dof == 1, "joints");
                Check(m.MarkerNames.Length == 6 && m.MarkerIndex("f2") == 4, "markers");
                Check(m.ImuNames.Length == 1 && m.ImuIndex("fore_imu") == 0, "imus");
                Check(m.LinkIndex("fore") == 2 && m.JointIndex("shoulder") == 0, "indices");
                double[] T = m.ForwardKinematics(QTrue);
                double[] z = m.MarkerPositions(QTrue);
                Check(T.Length == 48 && T[15] == 1.0 && z.Length == 18, "fk sizes");
                // marker u1 on link 1 (upper) at [0.04, 0, -0.05]
                for (int r = 0; r < 3; r++)
                {
                    double w = T[16 + 4 * r] * 0.04 + T[16 + 4 * r + 2] * -0.05 + T[16 + 4 * r + 3];
                    Check(Math.Abs(w - z[r]) < 1e-14, "fk places marker u1");
                }
                ObservabilityReport full = m.Observability(QTrue);
                Check(full.Rank == 4 && full.UnobservableJoints.Length == 0, "full rank");
                ObservabilityReport upper = m.Observability(QTrue, new bool[] { true, true, true, false, false, false });
                Check(upper.Rank == 3 && upper.UnobservableJoints.Length == 1 && upper.UnobservableJoints[0] == "elbow", "elbow unseen");
                SensorObservabilityReport all = m.SensorObservability(QTrue);
                Check(all.Rank == 4 && all.StateRank == 12 && all.Directions.Length == 0, "markers + IMU see all");
            }
            string imuOnly = "{\"imus\": [{\"name\": \"u\", \"link\": \"upper\", \"position\": [0.03, 0.0, -0.1]}, "
                + "{\"name\": \"f\", \"link\": \"fore\", \"position\": [0.0, 0.03, -0.1]}]}";
            using (Model m = Model.FromUrdfString(ArmUrdf, imuOnly))
            {
                SensorObservabilityReport r = m.SensorObservability(new double[4]);
                Check(r.Rank == 3 && r.Directions.Length == 1 && r.Directions[0] == "whole-body heading (rotation about the vertical)",
                    "IMU-only arm: heading unseen, not rank 0 (" + r.Rank + ": " + string.Join("; ", r.Directions) + ")");
            }
        });

        Run("flow on a static arm", () =>
        {
            using (Model m = Model.FromUrdfString(ArmUrdf, ArmLayout))
            {
                Config cfg = Config.Default();
                Check(cfg.MarkerStd == 0.005 && cfg.GravityZ == -9.81 && cfg.MarkerIterations == 1 && cfg.AdaptNoise == 1, "defaults");
                cfg.MarkerStd = 1e-3;
                double[] z = m.MarkerPositions(QTrue);
                using (Filter f = new Filter(m, cfg))
                {
                    int used = 0;
                    for (int k = 0; k < 200; k++)
                    {
                        f.Predict(0.01);
                        used = f.UpdateMarkers(z);
                    }
                    Check(used == 6, "all markers used");
                    double[] pred = f.PredictedMarkers();
                    for (int i = 0; i < 18; i++) Check(Math.Abs(pred[i] - z[i]) < 1e-6, "markers tracked");
                    double[] q, w, a;
                    f.GetState(out q, out w, out a);
                    for (int i = 0; i < 4; i++) Check(Math.Abs(q[i] - QTrue[i]) < 1e-5, "state");
                    Check(f.JointQuaternions().Length == 8 && f.JointRotations().Length == 18, "rotations");
                    Check(f.StateDim == 15 && f.Covariance.Length == 225 && f.GyroBias.Length == 3 && f.Velocities.Length == 4 && f.Accelerations.Length == 4, "sizes");
                    Check(f.MarkerStatus[0] == MarkerStatus.Used && !f.GateSuspended && f.MarkerNis.Length == 6, "stats");
                    Check(f.ReinitCount == 0 && !f.Reinitialized, "no re-initialisation while tracking");
                    z[3] = double.NaN;
                    f.Predict(0.01);
                    Check(f.UpdateMarkers(z) == 5 && f.MarkerStatus[1] == MarkerStatus.Occluded, "occlusion");
                    Check(f.MarkerWeights.Length == 6 && f.MarkerWeights[0] == 1.0, "weights default to 1");
                    f.SetMarkerWeights(new double[] { 1, 1, 1, 1, 0, 1 });
                    f.Predict(0.01);
                    Check(f.UpdateMarkers(z) == 4 && f.MarkerStatus[4] == MarkerStatus.Occluded, "weight 0 ignores a marker");
                    Fails(Status.InvalidArgument, () => f.SetMarkerWeights(new double[] { 1, 1, -1, 1, 1, 1 }), "negative weight");
                    Fails(Status.SizeMismatch, () => f.SetMarkerWeights(new double[] { 1 }), "one weight");
                    Check(f.MarkerWeights[4] == 0.0, "weights unchanged after an error");
                    f.SetMarkerWeights(new double[] { 1, 1, 1, 1, 1, 1 });
                    Check(f.UpdateImu(new double[] { 0, 0, 0 }, new double[] { 0, 0, 9.81 }) == 1 && f.ImuNis >= 0, "imu");
                    f.SetState(new double[] { 0.1, 0.2, -0.3, 0.4 }, new double[] { 1, 2, 3, 4 }, new double[] { -1, -2, -3, -4 });
                    f.GetState(out q, out w, out a);
                    Check(Math.Abs(q[3] - 0.4) < 1e-12 && w[2] == 3 && a[1] == -2, "set_state");
                    double[] gs = new double[600], acs = new double[600];
                    for (int k = 0; k < 200; k++)
                        for (int i = 0; i < 3; i++)
                        {
                            gs[3 * k + i] = k < 100 ? 0.8 * Math.Sin(0.2 * k + i) : 0.002 * (i + 1);
                            acs[3 * k + i] = i == 2 ? 9.81 : 0.0;
                        }
                    int s0, s1;
                    Check(f.InitializeGyroBiasFromFirstStill(gs, acs, 0.01, out s0, out s1) && s0 >= 100 && s0 <= 110 && s1 == 200 && Math.Abs(f.GyroBias[2] - 0.006) < 1e-12, "bias from the first still period");
                }
                cfg.Representation = Representation.Euler;
                using (Filter e = new Filter(m, cfg))
                {
                    Check(e.Model.Representation == Representation.Euler && e.Model.JointNames.Length == 4, "euler model");
                    Check(e.Model.LieJointNames.Length == 2 && e.Dof == 4, "euler lie joints");
                }
            }
        });

        Run("gimbal lock: LG-EKF stays on the truth, Euler EKF does not", () =>
        {
            double lie = GimbalMaxDf(Representation.Lie);
            double euler = GimbalMaxDf(Representation.Euler);
            Console.WriteLine(string.Format("     gimbal lock (C#), max D_F: LG-EKF {0:E3}, Euler EKF {1:E3}", lie, euler));
            Check(lie <= 1e-3, "LG-EKF D_F");
            Check(euler >= 10 * lie, "Euler D_F 10x");
        });

        Run("bad inputs throw with status and message and change nothing", () =>
        {
            Fails(Status.InvalidUrdf, () => Model.FromUrdfString("<robot name=\"x\"><link name="), "malformed URDF");
            Fails(Status.InvalidLayout, () => Model.FromUrdfString(ArmUrdf, "{\"markers\": ["), "malformed layout");
            Fails(Status.InvalidLayout, () => Model.FromUrdfString(ArmUrdf,
                "{\"markers\": [{\"name\": \"m\", \"link\": \"nowhere\", \"position\": [0, 0, 0]}]}"), "unknown link");
            Fails(Status.IoError, () => Model.FromUrdfFile("/nonexistent.urdf"), "missing file");
            Fails(Status.InvalidArgument, () => Model.FromUrdfString(ArmUrdf, null, 0x80), "unknown flags");
            Fails(Status.NullPointer, () => Model.FromUrdfString(null), "NULL urdf");
            using (Model m = Model.FromUrdfString(ArmUrdf, ArmLayout))
            {
                Fails(Status.UnknownName, () => m.JointIndex("knee"), "unknown joint");
                Fails(Status.UnknownName, () => m.MarkerIndex("LSHO"), "unknown marker");
                Fails(Status.SizeMismatch, () => m.ForwardKinematics(new double[3]), "short q");
                Fails(Status.NonFinite, () => m.MarkerPositions(new double[] { 0, double.NaN, 0, 0 }), "NaN q");
                Config bad = Config.Default();
                bad.MarkerStd = -1;
                Fails(Status.InvalidConfig, () => new Filter(m, bad), "negative marker_std");
                bad = Config.Default();
                bad.Representation = (Representation)7;
                Fails(Status.InvalidConfig, () => new Filter(m, bad), "unknown representation");
                double[] z = m.MarkerPositions(QTrue);
                using (Filter f = new Filter(m))
                {
                    for (int k = 0; k < 5; k++)
                    {
                        f.Predict(0.01);
                        f.UpdateMarkers(z);
                    }
                    double[] before = Snapshot(f);
                    Fails(Status.InvalidDt, () => f.Predict(0), "dt = 0");
                    Fails(Status.InvalidDt, () => f.Predict(-0.01), "dt < 0");
                    Fails(Status.InvalidDt, () => f.Predict(double.NaN), "dt NaN");
                    Fails(Status.InvalidDt, () => f.Predict(double.PositiveInfinity), "dt inf");
                    Fails(Status.SizeMismatch, () => f.UpdateMarkers(new double[17]), "17 marker values");
                    Fails(Status.SizeMismatch, () => f.UpdateMarkers(null), "null markers (an empty array)");
                    double[] inf = (double[])z.Clone();
                    inf[4] = double.PositiveInfinity;
                    Fails(Status.NonFinite, () => f.UpdateMarkers(inf), "infinite marker");
                    double[] occluded = new double[18];
                    for (int i = 0; i < 18; i++) occluded[i] = double.NaN;
                    Fails(Status.NotEnoughMarkers, () => f.InitializeFromMarkers(occluded), "all occluded init");
                    Fails(Status.SizeMismatch, () => f.UpdateImu(new double[2], new double[3]), "short gyro");
                    Fails(Status.NonFinite, () => f.UpdateImu(new double[3], new double[] { 0, double.NegativeInfinity, 0 }), "infinite accel");
                    Fails(Status.SizeMismatch, () => f.SetState(new double[3], new double[4], new double[4]), "short q");
                    Fails(Status.NonFinite, () => f.SetState(new double[] { 0, double.NaN, 0, 0 }, new double[4], new double[4]), "NaN q");
                    double[] ones = new double[225];
                    for (int i = 0; i < 225; i++) ones[i] = 1;
                    Fails(Status.NotPositiveDefinite, () => f.SetState(new double[4], new double[4], new double[4], ones), "rank-1 P");
                    Check(Same(before, Snapshot(f)), "state unchanged");
                    Check(f.UpdateMarkers(occluded) == 0, "occlusion is normal input");
                }
            }
        });

        Console.WriteLine(string.Format("csharp: {0} passed, {1} failed", passed, failed));
        return failed == 0 ? 0 : 1;
    }
}
