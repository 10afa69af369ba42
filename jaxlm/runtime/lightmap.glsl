// jaxlm runtime: sampling a jaxlm lightmap (GLSL 4.00+). See docs/runtime.md.
//
// Packed layouts ("optimized", "sorted"): every texel of the baked atlas lives somewhere in
// a packed atlas. The indirection (OUT/indirection.dds, R16G16_UINT, the ORIGINAL atlas size
// W x H, bound as a usampler2D) holds per original pixel the packed pixel (x, y). Filtering
// is done by hand: the four bilinear taps are taken in original-atlas space, each is looked
// up through the indirection, the five maps of the chosen config are read with texelFetch
// (no hardware filtering, no mips) and blended with the bilinear weights.
//
// Blocks layout ("blocks"): whole 4x4 blocks of the original atlas are shared. The
// indirection has one R16G16_UINT entry per block (ceil(W/4) x ceil(H/4)): the packed block
// (bx, by); original pixel (x, y) lives at packed pixel 4 * entry + (x & 3, y & 3). Same
// hand filtering as above; the original atlas size W x H is passed in (jaxlmSampleBlocks).
//
// Identity layout: no indirection; sample the maps with ordinary hardware bilinear filtering
// (GL_LINEAR, CLAMP_TO_EDGE) at uv * jaxlmIdentityUvScale (the maps are the baked atlas
// rounded up to multiples of 4: scale = (W / W', H / H')).
//
// Maps: {hq,lq}_{dir,dom,b0,b1,b2}.dds of one config (BC6H_UF16 lighting; dir as BC7_UNORM
// holding x*0.5+0.5, or BC6H_SF16 holding x: pass dirScale, dirOffset = (2, -1) or (1, 0)).
// jaxlm.rendering.sampling is the reference implementation of this file, operation by
// operation, in float32.

// Valve's RNM basis in tangent space (x = tangent, y = bitangent, z = normal); the same
// numbers as jaxlm.baker.frames.RNM_TANGENT_SPACE.
const vec3 JAXLM_RNM_BASIS[3] = vec3[3](
    vec3( 0.81649661,  0.0,        0.57735026),
    vec3(-0.40824822,  0.70710677, 0.57735026),
    vec3(-0.40824822, -0.70710677, 0.57735026));

struct JaxlmLightmap {
    vec3 dir;   // toward the dominant light (blended, not renormalized; 0 where no light)
    vec3 dom;   // its direct, shadowed irradiance
    vec3 b0;    // irradiance along the three RNM basis normals
    vec3 b1;
    vec3 b2;
};

// Bilinear taps in a size.x by size.y atlas: tap k (0..3) is (x0 + (k & 1), y0 + (k >> 1)),
// clamped to the edge, with weight (1 - fx or fx) * (1 - fy or fy).
void jaxlmTap(vec2 uv, ivec2 size, int k, out ivec2 texel, out float weight)
{
    vec2 p = uv * vec2(size) - 0.5;
    vec2 base = floor(p);
    vec2 f = p - base;
    ivec2 o = ivec2(k & 1, k >> 1);
    texel = clamp(ivec2(base) + o, ivec2(0), size - 1);
    weight = (o.x == 1 ? f.x : 1.0 - f.x) * (o.y == 1 ? f.y : 1.0 - f.y);
}

// A packed layout: the five maps at lightmap UV `uv`, filtered through the indirection.
JaxlmLightmap jaxlmSampleIndirect(vec2 uv, usampler2D indirection,
                                  sampler2D dirMap, sampler2D domMap,
                                  sampler2D b0Map, sampler2D b1Map, sampler2D b2Map,
                                  float dirScale, float dirOffset)
{
    ivec2 size = textureSize(indirection, 0);
    JaxlmLightmap r = JaxlmLightmap(vec3(0.0), vec3(0.0), vec3(0.0), vec3(0.0), vec3(0.0));
    for (int k = 0; k < 4; ++k) {
        ivec2 texel;
        float w;
        jaxlmTap(uv, size, k, texel, w);
        ivec2 packed = ivec2(texelFetch(indirection, texel, 0).xy);
        r.dir += w * texelFetch(dirMap, packed, 0).rgb;
        r.dom += w * texelFetch(domMap, packed, 0).rgb;
        r.b0 += w * texelFetch(b0Map, packed, 0).rgb;
        r.b1 += w * texelFetch(b1Map, packed, 0).rgb;
        r.b2 += w * texelFetch(b2Map, packed, 0).rgb;
    }
    r.dir = r.dir * dirScale + dirOffset;   // the weights sum to 1: decoding after blending is exact
    return r;
}

// The blocks layout: the five maps at lightmap UV `uv`, filtered through the per-block
// indirection of an atlasSize (W x H) original atlas.
JaxlmLightmap jaxlmSampleBlocks(vec2 uv, ivec2 atlasSize, usampler2D blockIndirection,
                                sampler2D dirMap, sampler2D domMap,
                                sampler2D b0Map, sampler2D b1Map, sampler2D b2Map,
                                float dirScale, float dirOffset)
{
    JaxlmLightmap r = JaxlmLightmap(vec3(0.0), vec3(0.0), vec3(0.0), vec3(0.0), vec3(0.0));
    for (int k = 0; k < 4; ++k) {
        ivec2 texel;
        float w;
        jaxlmTap(uv, atlasSize, k, texel, w);
        ivec2 packed = ivec2(texelFetch(blockIndirection, texel >> 2, 0).xy) * 4 + (texel & 3);
        r.dir += w * texelFetch(dirMap, packed, 0).rgb;
        r.dom += w * texelFetch(domMap, packed, 0).rgb;
        r.b0 += w * texelFetch(b0Map, packed, 0).rgb;
        r.b1 += w * texelFetch(b1Map, packed, 0).rgb;
        r.b2 += w * texelFetch(b2Map, packed, 0).rgb;
    }
    r.dir = r.dir * dirScale + dirOffset;
    return r;
}

// The identity layout: hardware bilinear (GL_LINEAR, CLAMP_TO_EDGE) of the maps.
JaxlmLightmap jaxlmSampleIdentity(vec2 uv, vec2 jaxlmIdentityUvScale,
                                  sampler2D dirMap, sampler2D domMap,
                                  sampler2D b0Map, sampler2D b1Map, sampler2D b2Map,
                                  float dirScale, float dirOffset)
{
    vec2 st = uv * jaxlmIdentityUvScale;
    return JaxlmLightmap(texture(dirMap, st).rgb * dirScale + dirOffset, texture(domMap, st).rgb,
                         texture(b0Map, st).rgb, texture(b1Map, st).rgb, texture(b2Map, st).rgb);
}

// Half-Life 2's RNM weights for a tangent-space normal (vec3(0, 0, 1) without a normal map:
// 1/3 each): saturate(n . B_k)^2, normalized.
vec3 jaxlmRnmWeights(vec3 normalTS)
{
    vec3 dp = clamp(vec3(dot(normalTS, JAXLM_RNM_BASIS[0]), dot(normalTS, JAXLM_RNM_BASIS[1]),
                         dot(normalTS, JAXLM_RNM_BASIS[2])), 0.0, 1.0);
    dp *= dp;
    float total = dp.x + dp.y + dp.z;
    return total > 0.0 ? dp / total : vec3(1.0 / 3.0);
}

// The diffuse lightmap lighting of a pixel: the three basis irradiances blended by the RNM
// weights of its tangent-space normal.
vec3 jaxlmShade(JaxlmLightmap l, vec3 normalTS)
{
    vec3 w = jaxlmRnmWeights(normalTS);
    return w.x * l.b0 + w.y * l.b1 + w.z * l.b2;
}
