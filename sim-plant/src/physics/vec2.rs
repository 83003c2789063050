//! A planar vector: the table plane is all the model needs. It is nalgebra's `Vector2<f64>`
//! (the design card's library for geometry); [`Planar`] adds what the model uses beyond
//! nalgebra's own operations: the unit vector at an angle, the scalar (z) cross product, a
//! rotation by a given (sin, cos) and omega x r.

/// A vector in the table plane, m (or m/s, N).
pub(crate) type V2 = nalgebra::Vector2<f64>;

/// The planar operations of [`V2`] beyond nalgebra's.
pub(crate) trait Planar: Sized {
    /// The zero vector.
    const ZERO: Self;
    /// Unit vector at angle `a` (rad) from the x axis.
    fn unit(a: f64) -> Self;
    /// z component of the cross product.
    fn cross_z(self, o: Self) -> f64;
    /// Rotate by the angle whose (sin, cos) is given.
    fn rot(self, s: f64, c: f64) -> Self;
    /// Rotate by -angle (into a frame) given (sin, cos).
    fn rot_inv(self, s: f64, c: f64) -> Self;
    /// omega x self (omega along z).
    fn perp_scaled(self, omega: f64) -> Self;
}

impl Planar for V2 {
    const ZERO: V2 = V2::new(0.0, 0.0);

    #[inline]
    fn unit(a: f64) -> Self {
        let (s, c) = a.sin_cos();
        V2::new(c, s)
    }

    #[inline]
    fn cross_z(self, o: V2) -> f64 {
        self.x * o.y - self.y * o.x
    }

    #[inline]
    fn rot(self, s: f64, c: f64) -> Self {
        V2::new(c * self.x - s * self.y, s * self.x + c * self.y)
    }

    #[inline]
    fn rot_inv(self, s: f64, c: f64) -> Self {
        V2::new(c * self.x + s * self.y, -s * self.x + c * self.y)
    }

    #[inline]
    fn perp_scaled(self, omega: f64) -> Self {
        V2::new(-omega * self.y, omega * self.x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn planar_operations() {
        let a = V2::new(1.0, 2.0);
        let b = V2::new(3.0, -1.0);
        assert_eq!(a.cross_z(b), -7.0);
        assert_eq!(a.dot(&b), 1.0);
        let (s, c) = 0.3f64.sin_cos();
        let r = a.rot(s, c).rot_inv(s, c);
        assert!((r - a).norm() < 1e-15);
        assert_eq!(a.perp_scaled(2.0), V2::new(-4.0, 2.0));
        assert!((V2::unit(0.5).norm() - 1.0).abs() < 1e-15);
        assert_eq!(<V2 as Planar>::ZERO, V2::zeros());
    }
}
