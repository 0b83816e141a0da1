//! Lane masks for 16-lane AVX-512 loads and stores at the ragged edges of a row.

/// Bit `l` set for each lane `l` in `0..16` whose column `start + l` lies in `0..len` and whose
/// output column `out_start + l` lies below `out_len`.
#[inline(always)]
pub(crate) fn lane_mask(start: isize, len: usize, out_start: usize, out_len: usize) -> u16 {
    let lo = (-start).clamp(0, 16);
    let hi_in = (len as isize - start).clamp(0, 16);
    let hi_out = (out_len as isize - out_start as isize).clamp(0, 16);
    let hi = hi_in.min(hi_out);
    if hi <= lo {
        return 0;
    }
    let upto = |n: isize| if n >= 16 { u32::MAX } else { (1u32 << n) - 1 };
    ((upto(hi) & !upto(lo)) & 0xffff) as u16
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lane_mask_matches_lane_by_lane_definition() {
        for start in -20isize..40 {
            for len in 0..40 {
                for out_start in 0..20 {
                    for out_len in [0, 5, 16, 20, 33] {
                        let mut want = 0u16;
                        for lane in 0..16 {
                            let i = start + lane as isize;
                            if i >= 0 && (i as usize) < len && out_start + lane < out_len {
                                want |= 1 << lane;
                            }
                        }
                        assert_eq!(lane_mask(start, len, out_start, out_len), want);
                    }
                }
            }
        }
    }
}
